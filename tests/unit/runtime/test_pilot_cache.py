"""The pilots' cache (harmonicvesicle.runtime.step_choice.cached_accuracy_step).

The pilots are deterministic, so a cached choice must equal a computed one exactly; the cache must be keyed by
every input (a changed tolerance, flow or vesicle is a new pilot), survive a damaged file (computed again and
replaced) and be off with HARMONICVESICLE_PILOT_CACHE=0.
"""

import json
import textwrap

import pytest

import harmonicvesicle.runtime.step_choice as sc
from harmonicvesicle.config.scene import load_scene, with_output
from harmonicvesicle.runtime import make_plan

SCENE = """
name = "pilot cache"
[vesicle]
radius_um = 10.0
excess_area = 0.64
viscosity_contrast = 1.0
bending_rigidity_kT = 25.0
[medium]
viscosity_mPa_s = 10.0
temperature_K = 295.0
[[flow]]
duration_s = 30.0
S = 30.0
Lambda = 0.57
[model]
q_max = 3
odd_modes = true
noise = true
energy = "expanded"
[run]
ensemble = 2
seed = 3
sample_interval_s = 1.0
chunk_samples = 10
[output]
path = "p.nc"
"""


def _plan(tmp_path, cache, text=SCENE):
    p = tmp_path / "scene.toml"
    p.write_text(textwrap.dedent(text))
    return make_plan(with_output(load_scene(p), str(tmp_path / "p.nc")), cache_dir=cache)


@pytest.fixture
def counted(monkeypatch):
    """Counts the pilots that really run."""
    calls = []
    real = sc.accuracy_step

    def counting(*a, **k):
        calls.append(a[1:3])
        return real(*a, **k)

    monkeypatch.setattr(sc, "accuracy_step", counting)
    monkeypatch.delenv("HARMONICVESICLE_PILOT_CACHE", raising=False)
    return calls


def _pilot_files(cache):
    return sorted((cache / "pilots").glob("*.json")) if (cache / "pilots").exists() else []


def test_a_cached_choice_equals_the_computed_one(tmp_path, cache, counted, monkeypatch):
    """The second plan of the same scene reads the pilot (no pilot runs) and is the same plan: the same steps
    and the same step_choice attribute to the character; with the cache off, the pilot runs and agrees."""
    import shutil
    from pathlib import Path

    kc = tmp_path / "kc"
    shutil.copytree(cache, kc, ignore=shutil.ignore_patterns("pilots"))
    first = _plan(tmp_path, str(kc))
    assert len(counted) == 1 and len(_pilot_files(kc)) == 1
    second = _plan(tmp_path, str(kc))
    assert len(counted) == 1
    assert second.steps == first.steps and second.attrs["step_choice"] == first.attrs["step_choice"]
    monkeypatch.setenv("HARMONICVESICLE_PILOT_CACHE", "0")
    third = _plan(tmp_path, str(kc))
    assert len(counted) == 2 and third.steps == first.steps
    assert third.attrs["step_choice"] == first.attrs["step_choice"]
    assert json.loads(Path(_pilot_files(kc)[0]).read_text())["step"] == first.steps[0]


def test_every_input_is_in_the_key(tmp_path, cache, counted):
    """A changed tolerance, flow, excess area or stepper setting is a new pilot (a new file); the same inputs
    are the same key."""
    import shutil

    kc = tmp_path / "kc"
    shutil.copytree(cache, kc, ignore=shutil.ignore_patterns("pilots"))
    _plan(tmp_path, str(kc))
    variants = [SCENE.replace("Lambda = 0.57", "Lambda = 0.6"),
                SCENE.replace("excess_area = 0.64", "excess_area = 0.65"),
                SCENE.replace("chunk_samples = 10", "chunk_samples = 10\nstep_tolerance_rad = 0.005"),
                SCENE.replace("ensemble = 2", "ensemble = 1")]
    for k, text in enumerate(variants, start=2):
        _plan(tmp_path, str(kc), text)
        assert len(counted) == k and len(_pilot_files(kc)) == k
    _plan(tmp_path, str(kc), variants[0])
    assert len(counted) == len(variants) + 1


def test_a_damaged_file_is_computed_again_and_replaced(tmp_path, cache, counted):
    import shutil

    kc = tmp_path / "kc"
    shutil.copytree(cache, kc, ignore=shutil.ignore_patterns("pilots"))
    first = _plan(tmp_path, str(kc))
    f = _pilot_files(kc)[0]
    f.write_text('{"format": 1, "key": "not this one", "step": 1.0, "info": {}}')
    again = _plan(tmp_path, str(kc))
    assert len(counted) == 2 and again.steps == first.steps
    assert json.loads(f.read_text())["key"] == f.stem
    f.write_text("{trunc")
    assert _plan(tmp_path, str(kc)).steps == first.steps and len(counted) == 3
