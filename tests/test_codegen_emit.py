"""Tests of the emitted kernels (data modules), the loader (whose methods run harmonicvesicle.spectral)
and the command line.

Tolerances: comparisons of the compiled kernel with the exact (sympy) drift
are at double round-off, 1e-12 relative to the largest term; area
conservation is a cancellation of terms of size |grad A| |rates|, checked at
1e-12 of that scale.
"""

import hashlib
import os
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from codegen.emit import emit, render
from codegen.keys import TruncationKey
from codegen.model import build_model, symbolic_drift
from codegen.runtime_loader import KernelError, find_kernel, load_kernel

from kernel_checks import ETA, KAPPA, R0, assert_drift_conserves_area  # noqa: E402


@pytest.fixture(scope="module")
def outdir(tmp_path_factory):
    return str(tmp_path_factory.mktemp("kernels"))


@pytest.fixture(scope="module")
def kernel3(outdir):
    return load_kernel(emit(TruncationKey(3), outdir))


def test_byte_identical_and_named_by_hash(tmp_path):
    """Identical inputs give byte-identical files whose name carries the sha256 of the inputs."""
    key = TruncationKey(3, symmetric_only=True)
    p1 = emit(key, str(tmp_path / "a"))
    p2 = emit(key, str(tmp_path / "b"))
    b1, b2 = open(p1, "rb").read(), open(p2, "rb").read()
    assert b1 == b2
    assert hashlib.sha256(key.canonical_json().encode()).hexdigest()[:16] in os.path.basename(p1)
    assert render(build_model(key)) == b1.decode()
    assert os.path.basename(p1) != TruncationKey(3).file_name()


def test_kernel_matches_exact_drift(kernel3):
    """The compiled drift equals the sympy drift of the same model (q_max = 3, all modes) at a random state."""
    model = build_model(TruncationKey(3))
    rng = np.random.default_rng(3)
    u = 0.1 * rng.normal(size=len(model.modes))
    s, om, lam = 2.0, 1.5, 3.0
    a = [sp.Float(x, 30) for x in u]
    exact, sig = symbolic_drift(model, a, sp.Float(s), sp.Float(om), kappa=sp.Float(KAPPA, 30),
                                eta=sp.Float(ETA, 30), r0=sp.Float(R0, 30))
    from codegen.hydro import viscosity_contrast
    exact = np.array([float(e.subs(viscosity_contrast, lam)) for e in exact])
    got = kernel3.drift(u, s, om, lam, KAPPA, ETA, R0)
    np.testing.assert_allclose(got, exact, rtol=0, atol=1e-12 * np.max(np.abs(exact)))
    assert abs(kernel3.tension(u, s, om, lam, KAPPA, ETA, R0) - float(sig.subs(viscosity_contrast, lam))) \
        < 1e-12 * abs(float(sig.subs(viscosity_contrast, lam)))


def test_area_conserved_by_deterministic_flow(kernel3):
    """With the generated tension dA/dt = grad A . du/dt = 0 to round-off, for random states and flows;
    and along an integrated trajectory A changes only at the integrator's tolerance."""
    assert_drift_conserves_area(kernel3)


def test_noise_amplitudes_and_mode_table(kernel3):
    """Noise amplitude sqrt(2 kT Gamma_l/(eta r0^3)) per real mode; mode table lists (l, m) in state order."""
    lam, kT = 2.0, 4.1e-21
    amp = kernel3.noise_amplitudes(lam, ETA, R0, kT)
    for (l, m), a in zip(kernel3.modes, amp):
        gam = l * (l + 1) / (lam * (2 * l ** 3 + 3 * l ** 2 - 5) + 2 * l ** 3 + 3 * l ** 2 + 4)
        assert abs(a - np.sqrt(2 * kT * gam / (ETA * R0 ** 3))) < 1e-12 * a
    assert [tuple(x) for x in kernel3.modes][:5] == [(2, -2), (2, -1), (2, 0), (2, 1), (2, 2)]


def test_loader_rejects_corrupted_stale_and_renamed(tmp_path):
    """A flipped byte in the body, an edited header, an old codegen version or a renamed file is refused."""
    path = emit(TruncationKey(2), str(tmp_path))
    text = open(path).read()
    bad = tmp_path / os.path.basename(path).replace(".py", "_x.py")

    def write(t, name=path):
        with open(name, "w") as fh:
            fh.write(t)

    write(text.replace("N_MODES = 5", "N_MODES = 6"))
    with pytest.raises(KernelError, match="body"):
        load_kernel(path)
    write(text.replace('"q_max":2', '"q_max":3', 1))
    with pytest.raises(KernelError, match="input_sha256"):
        load_kernel(path)
    old = text.replace("# codegen_version: 0.1.0", "# codegen_version: 0.0.1")
    write(old)
    with pytest.raises(KernelError, match="stale"):
        load_kernel(path)
    write(text)
    assert load_kernel(path).inputs["q_max"] == 2
    with pytest.raises(KernelError, match="made for"):
        load_kernel(path, TruncationKey(2, symmetric_only=True))
    with pytest.raises(KernelError, match="generate it"):
        find_kernel(TruncationKey(5), str(tmp_path))
    os.rename(path, str(tmp_path / "renamed.py"))
    with pytest.raises(KernelError, match="file name"):
        load_kernel(str(tmp_path / "renamed.py"))


def test_loader_does_not_import_sympy(outdir):
    """The runtime loader works in a process where sympy cannot be imported."""
    path = emit(TruncationKey(2), outdir)
    code = ("import sys; sys.modules['sympy'] = None\n"
            "from codegen.runtime_loader import load_kernel\n"
            f"k = load_kernel({path!r}); import numpy as np\n"
            "print(k.drift(np.full(5, 0.1), 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)[0])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=os.getcwd())
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("args, option", [
    (["--q-max", "1"], "--q-max"), (["--q-max", "two"], "--q-max"), (["--q-max", "2.5"], "--q-max"),
    (["--q-max", "3", "--odd", "--no-odd"], "--no-odd"), (["--q-max", "3", "--q-max", "4"], "--q-max"),
    (["--q-max", "3", "--hydrodynamics", "second"], "--hydrodynamics"),
    (["--q-max", "3", "--energy-order", "5"], "--energy-order"),
])
def test_cli_bad_input(tmp_path, args, option):
    """Bad input gives a non-zero exit, an error naming the option, and writes nothing."""
    r = subprocess.run([sys.executable, "-m", "codegen", *args, "--out", str(tmp_path)], capture_output=True,
                       text=True)
    assert r.returncode != 0 and option in r.stderr
    assert os.listdir(tmp_path) == []


def test_cli_unwritable_dir_and_success(tmp_path):
    """An unwritable --out is refused by name; a good call prints the path and the cost."""
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    r = subprocess.run([sys.executable, "-m", "codegen", "--q-max", "2", "--out", str(ro)], capture_output=True,
                       text=True)
    os.chmod(ro, 0o700)
    if os.geteuid() != 0:  # root ignores permissions
        assert r.returncode != 0 and "--out" in r.stderr and os.listdir(ro) == []
    afile = tmp_path / "afile"
    afile.write_text("x")
    r = subprocess.run([sys.executable, "-m", "codegen", "--q-max", "2", "--out", str(afile / "sub")],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "--out" in r.stderr and afile.read_text() == "x"
    r = subprocess.run([sys.executable, "-m", "codegen", "--q-max", "2", "--out", str(tmp_path / "ok")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    path = r.stdout.splitlines()[0]
    assert os.path.exists(path) and "cost:" in r.stdout
    assert [f for f in os.listdir(tmp_path / "ok") if f.startswith(".tmp")] == []
