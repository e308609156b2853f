"""Tests of the emitted kernels (JSON data files), the loader (whose methods run harmonicvesicle.model.spectral)
and the command line.

Tolerances: comparisons of the compiled kernel with the exact (sympy) drift
are at double round-off, 1e-12 relative to the largest term; area
conservation is a cancellation of terms of size |grad A| |rates|, checked at
1e-12 of that scale.
"""

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import sympy as sp

from codegen.emit import emit, render
from codegen.keys import KERNEL_FORMAT, TruncationKey, canonical_sha256
from codegen.model import build_model, symbolic_drift
from harmonicvesicle.kernels.loader import KernelError, find_kernel, load_kernel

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
    assert p1.endswith(".json") and json.loads(b1)["format"] == KERNEL_FORMAT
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


def _rewrite(path, doc, rehash=False):
    """Write a kernel document back (any JSON layout verifies: the hashes are of the canonical content)."""
    if rehash:
        doc["body_sha256"] = canonical_sha256(doc["body"])
    with open(path, "w") as fh:
        json.dump(doc, fh)


def test_loader_rejects_corrupted_stale_and_renamed(tmp_path):
    """A changed value in the body, an edited header, an old codegen version, a file of another format or
    a renamed file is refused, by a KernelError naming the file and the reason."""
    path = emit(TruncationKey(2), str(tmp_path))
    text = open(path).read()
    doc = json.loads(text)
    assert path.endswith(".json") and doc["format"] == KERNEL_FORMAT

    def edited(change, rehash=False):
        d = json.loads(text)
        change(d)
        _rewrite(path, d, rehash)

    edited(lambda d: d["body"].__setitem__("n_modes", 6))
    with pytest.raises(KernelError, match="body does not match body_sha256") as err:
        load_kernel(path)
    assert path in str(err.value)
    edited(lambda d: d["inputs"].__setitem__("q_max", 3))
    with pytest.raises(KernelError, match="input_sha256"):
        load_kernel(path)
    edited(lambda d: d.__setitem__("codegen_version", "0.0.1"))
    with pytest.raises(KernelError, match="stale"):
        load_kernel(path)
    edited(lambda d: d.__setitem__("format", "harmonicvesicle.kernel/0"))
    with pytest.raises(KernelError, match="format"):
        load_kernel(path)
    edited(lambda d: d.__setitem__("extra", 1))
    with pytest.raises(KernelError, match="unexpected"):
        load_kernel(path)
    edited(lambda d: d.__setitem__("generated_by", "someone"))
    with pytest.raises(KernelError, match="generated_by"):
        load_kernel(path)
    with open(path, "w") as fh:
        fh.write(text.replace('"n_modes": 5', '"n_modes": NaN'))
    with pytest.raises(KernelError, match="not valid JSON"):
        load_kernel(path)
    with open(path, "w") as fh:
        fh.write(text[: len(text) // 2])
    with pytest.raises(KernelError, match="not valid JSON"):
        load_kernel(path)
    _rewrite(path, json.loads(text))                 # another layout of the same content verifies
    assert load_kernel(path).inputs["q_max"] == 2
    with open(path, "w") as fh:
        fh.write(text)
    assert load_kernel(path).inputs["q_max"] == 2
    with pytest.raises(KernelError, match="made for"):
        load_kernel(path, TruncationKey(2, symmetric_only=True))
    with pytest.raises(KernelError, match="generate it"):
        find_kernel(TruncationKey(5), str(tmp_path))
    os.rename(path, str(tmp_path / "renamed.json"))
    with pytest.raises(KernelError, match="file name"):
        load_kernel(str(tmp_path / "renamed.json"))


@pytest.mark.parametrize("case, reason", [
    ("index_out_of_range", "index outside"), ("negative_index", "index outside"),
    ("unsorted_row", "not sorted"), ("repeated_row", "strictly increasing"), ("short_table", "rows"),
    ("float_index", "non-integers"), ("string_coefficient", "non-numbers"), ("bool_value", "true"),
    ("mobility_float", "'p/q'"), ("mobility_unreduced", "lowest terms"), ("mobility_degrees", "degrees"),
    ("zero_denominator", "zero denominator"), ("huge_float", "not valid JSON"), ("mode_out_of_range", "modes"),
])
def test_loader_rejects_malformed_tables_even_with_fresh_hash(tmp_path, case, reason):
    """Tables are checked beyond the hash (the compiled loops do not check bounds): a body rewritten with a
    fresh body_sha256 is still refused if an index is out of range or unsorted, a table has the wrong
    shape or type, a value is not finite, a rational coefficient is not "p/q" in lowest terms, or the
    mobility does not cover exactly the degrees of the mode table."""
    path = emit(TruncationKey(3), str(tmp_path))
    doc = json.loads(open(path).read())
    b = doc["body"]
    if case == "index_out_of_range":
        b["cubic_index"][-1][2] = b["n_modes"]
    elif case == "negative_index":
        b["rot_index"][0][1] = -1
    elif case == "unsorted_row":
        b["cubic_index"][0] = b["cubic_index"][0][::-1]
    elif case == "repeated_row":
        b["cubic_index"][1] = b["cubic_index"][0]
    elif case == "short_table":
        b["quad"].pop()
    elif case == "float_index":
        b["strain_index"][0] = 0.5
    elif case == "string_coefficient":
        b["cubic_coef"][0][0] = "1.0"
    elif case == "bool_value":
        b["cubic_index"][0][0] = False
    elif case == "mobility_float":
        b["mobility"][0]["numerator"] = ["6"]
    elif case == "mobility_unreduced":
        b["mobility"][0]["numerator"] = ["12/2"]
    elif case == "mobility_degrees":
        b["mobility"].pop()
    elif case == "zero_denominator":
        b["strain_coefficient"]["denominator"] = ["0/1"]
    elif case == "mode_out_of_range":
        b["modes"][0] = [2, 3]
    _rewrite(path, doc, rehash=True)
    if case == "huge_float":
        text = open(path).read()
        with open(path, "w") as fh:
            fh.write(text.replace('"area_constant": 12.566370614359172', '"area_constant": 1e999'))
    with pytest.raises(KernelError, match=reason) as err:
        load_kernel(path)
    assert path in str(err.value) and ("malformed" in str(err.value) or case == "huge_float")


def test_mobility_and_strain_coefficient_equal_the_derivation(tmp_path):
    """The artefact's mobility per mode and strain coefficient, evaluated from their exact coefficients,
    equal the sympy expressions of codegen/hydro.py (Lamb's solution) at several lambda: correctly
    rounded (exactly the double nearest to the exact value of the expression at that double), and equal
    to the closed forms Gamma_l = l(l+1)/[lambda(2l^3+3l^2-5) + 2l^3+3l^2+4], c = 60/(23 lambda+32) to
    round-off."""
    from fractions import Fraction

    from codegen import hydro

    key = TruncationKey(6, symmetric_only=True)
    k = load_kernel(emit(key, str(tmp_path)), key)
    degrees = sorted({int(l) for l in k.modes[:, 0]})
    assert degrees == [2, 3, 4, 5, 6]
    for lam in (0.0, 0.01, 0.3, 1.0, 2.5, 7.0, 1e3):
        exact_lam = sp.Rational(Fraction(lam).numerator, Fraction(lam).denominator)

        def nearest(expr):
            r = sp.Rational(expr.subs(hydro.viscosity_contrast, exact_lam))
            return int(r.p) / int(r.q)                    # correctly rounded (Python int true division)

        gamma = k.module.mobility(lam)
        assert gamma.shape == (len(k.modes),) and gamma.dtype == np.float64
        for (l, _), g in zip(k.modes, gamma):
            assert g == nearest(hydro.mobility(int(l)))
            closed = l * (l + 1) / (lam * (2 * l ** 3 + 3 * l ** 2 - 5) + 2 * l ** 3 + 3 * l ** 2 + 4)
            assert abs(g - closed) <= 4e-16 * closed
        c = k.module.strain_coefficient(lam)
        assert isinstance(c, float) and c == nearest(hydro.strain_coefficient())
        assert abs(c - 60 / (23 * lam + 32)) <= 4e-16 * c
        np.testing.assert_array_equal(k.mobility(lam), gamma)
        assert k.strain_coefficient(lam) == c


def test_loader_does_not_import_sympy(outdir):
    """The runtime loader works in a process where sympy cannot be imported."""
    path = emit(TruncationKey(2), outdir)
    code = ("import sys; sys.modules['sympy'] = None\n"
            "from harmonicvesicle.kernels.loader import load_kernel\n"
            f"k = load_kernel({path!r}); import numpy as np\n"
            "print(k.drift(np.full(5, 0.1), 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)[0])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=os.getcwd())
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("args, option", [
    (["--q-max", "1"], "--q-max"), (["--q-max", "two"], "--q-max"), (["--q-max", "2.5"], "--q-max"),
    (["--q-max", "3", "--odd", "--no-odd"], "--no-odd"), (["--q-max", "3", "--q-max", "4"], "--q-max"),
    (["--q-max", "3", "--hydrodynamics", "third"], "--hydrodynamics"),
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
