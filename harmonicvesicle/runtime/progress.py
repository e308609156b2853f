"""The optional progress bar of runs and sweeps (tqdm, the ``[progress]`` extra)."""


def progress_bar(enabled: bool, total: int, unit: str, desc: str, initial: int = 0):
    """A tqdm bar when ``enabled`` and tqdm is installed, else None (callers test ``if bar``)."""
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, unit=unit, desc=desc)
