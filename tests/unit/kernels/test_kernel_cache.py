"""Tests of the caches of codegen: kernel keys carry the digest of the derivation sources; kernels
and the on-disk Gaunt (cubic coupling) cache are verified JSON data that is never imported, executed or
unpickled, and a cached file that fails verification is regenerated.

All fast (kernels at q_max <= 3; the couplings at q_max <= 4).
"""

import ast
import hashlib
import json
import os
import pickle
import shutil
import subprocess
import sys
from fractions import Fraction

import numpy as np
import pytest

import codegen
from codegen import basis, keys
from codegen.basis import Mode, couplings_cache_path, cubic_couplings, mode_table
from codegen.emit import emit
from codegen.keys import DERIVATION_SOURCES, TruncationKey, source_digest
from harmonicvesicle.kernels.loader import KernelError, find_kernel, load_kernel

CODEGEN_DIR = os.path.dirname(os.path.abspath(codegen.__file__))
REPO = os.path.dirname(CODEGEN_DIR)


# ------------------------------------------------------------------ source digest and kernel key
def _codegen_imports(name: str) -> set:
    """Codegen files imported (anywhere in the file, at any depth) by codegen/<name>."""
    tree = ast.parse(open(os.path.join(CODEGEN_DIR, name), encoding="utf-8").read())
    out = set()
    for node in ast.walk(tree):
        mods = []
        if isinstance(node, ast.ImportFrom):
            if node.level == 1 or (node.level == 0 and (node.module or "").split(".")[0] == "codegen"):
                base = node.module if node.level == 1 else (node.module or "").partition(".")[2]
                if base:
                    mods.append(base.split(".")[0])
                else:                                   # from . import x: a submodule or a name of __init__
                    for alias in node.names:
                        mods.append(alias.name if os.path.exists(os.path.join(CODEGEN_DIR, alias.name + ".py"))
                                    else "__init__")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] == "codegen":
                    mods.append(parts[1] if len(parts) > 1 else "__init__")
        for m in mods:
            out.add(m + ".py")
            out.add("__init__.py")                      # importing a submodule runs the package first
    return out


def test_derivation_sources_are_the_import_closure_of_emit():
    """DERIVATION_SOURCES is exactly emit.py plus every codegen module it imports, transitively
    (so a new derivation module cannot be left out of the kernel key unnoticed)."""
    closure, todo = set(), ["emit.py"]
    while todo:
        name = todo.pop()
        if name in closure:
            continue
        closure.add(name)
        todo.extend(_codegen_imports(name) - closure)
    assert closure == set(DERIVATION_SOURCES)
    assert list(DERIVATION_SOURCES) == sorted(DERIVATION_SOURCES)        # fixed order


def test_source_digest_is_sha256_of_the_files_without_sympy():
    """The digest is the documented sha256 over (name, length, bytes) of the sources, and the key, the
    file name and the loader's checks work in a process where sympy cannot be imported."""
    h = hashlib.sha256(b"harmonicvesicle codegen sources v1\n")
    for name in DERIVATION_SOURCES:
        data = open(os.path.join(CODEGEN_DIR, name), "rb").read()
        h.update(name.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
    assert source_digest() == h.hexdigest()
    key = TruncationKey(2)
    assert json.loads(key.canonical_json())["source_sha256"] == source_digest()
    code = ("import sys; sys.modules['sympy'] = None\n"
            "from codegen.keys import TruncationKey, source_digest\n"
            "print(source_digest()); print(TruncationKey(2).file_name())")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [source_digest(), key.file_name()]


def _edited_copy(tmp_path, name="geometry.py"):
    """A copy of the codegen package with a comment added to one derivation source."""
    dst = tmp_path / "copy" / "codegen"
    shutil.copytree(CODEGEN_DIR, dst, ignore=shutil.ignore_patterns("__pycache__"))
    with open(dst / name, "a", encoding="utf-8") as fh:
        fh.write("# a comment: the derivation sources changed\n")
    return dst


@pytest.mark.parametrize("edited", ["geometry.py", "__init__.py"])
def test_changed_derivation_source_gives_new_key_and_name(tmp_path, monkeypatch, edited):
    """Editing only a comment of a derivation source (no CODEGEN_VERSION bump) changes the source digest,
    the key's hash and the kernel file name; the digest of an unchanged copy is the original's."""
    key = TruncationKey(3, symmetric_only=True)
    name0, digest0 = key.file_name(), source_digest()
    same = tmp_path / "same" / "codegen"
    shutil.copytree(CODEGEN_DIR, same, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(keys, "SOURCE_DIR", str(same))
    assert source_digest() == digest0 and key.file_name() == name0
    monkeypatch.setattr(keys, "SOURCE_DIR", str(_edited_copy(tmp_path, edited)))
    assert source_digest() != digest0
    assert key.file_name() != name0
    assert key.file_name()[:-len("0123456789abcdef.json")] == name0[:-len("0123456789abcdef.json")]
    assert key.file_name().endswith(".json")
    d0 = json.loads(key.canonical_json())
    assert d0["source_sha256"] == source_digest() and d0["codegen_version"] == codegen.CODEGEN_VERSION


def test_edited_package_copy_names_kernels_differently(tmp_path):
    """The same through the real import path: a copy of the package with an edited comment, imported in a
    fresh process, names the kernel of the same key differently (SOURCE_DIR is the package's own)."""
    dst = _edited_copy(tmp_path, "model.py")
    code = "from codegen.keys import TruncationKey; print(TruncationKey(2).file_name())"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=str(dst.parent),
                       env=dict(os.environ, PYTHONPATH=str(dst.parent)))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() != TruncationKey(2).file_name()
    assert r.stdout.strip().startswith("hvkernel_q2_odd_all_leading_e3_")


def test_loader_rejects_kernel_of_other_sources(tmp_path, monkeypatch):
    """A kernel emitted from other derivation sources is stale: the loader refuses it by its recorded
    source digest (even renamed to the new key's name), and find_kernel of the new key does not see it."""
    key = TruncationKey(2)
    path = emit(key, str(tmp_path / "k"))
    doc = json.loads(open(path, encoding="utf-8").read())
    assert doc["source_sha256"] == doc["inputs"]["source_sha256"] == source_digest()
    assert load_kernel(path, key).inputs["source_sha256"] == source_digest()
    monkeypatch.setattr(keys, "SOURCE_DIR", str(_edited_copy(tmp_path)))
    with pytest.raises(KernelError, match="stale"):
        load_kernel(path)
    renamed = os.path.join(os.path.dirname(path), key.file_name())
    assert renamed != path
    shutil.copy(path, renamed)
    with pytest.raises(KernelError, match="source"):
        find_kernel(key, os.path.dirname(path))
    os.unlink(renamed)
    with pytest.raises(KernelError, match="generate it"):
        find_kernel(key, os.path.dirname(path))


def test_header_source_digest_must_match_inputs(tmp_path):
    """A header whose source_sha256 disagrees with the current sources (a hand edit) is refused; so is one
    that disagrees with the digest inside its inputs."""
    path = emit(TruncationKey(2), str(tmp_path))
    text = open(path, encoding="utf-8").read()
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text.replace(f'"source_sha256": "{source_digest()}",\n', '"source_sha256": "' + "0" * 64 + '",\n'))
    with pytest.raises(KernelError, match="stale"):
        load_kernel(path)


def test_emitted_kernel_is_json_data(tmp_path):
    """The emitted kernel is a JSON document of data (no code: no drift, gradients, numba, imports); its
    floats round-trip exactly and its body hashes (canonical JSON) to body_sha256. The loaded data keep
    the interface of the former module (mode_table, tables, mobility, strain_coefficient, constants)."""
    import types

    k = load_kernel(emit(TruncationKey(2), str(tmp_path)))
    assert k.path.endswith(".json")
    text = open(k.path, encoding="utf-8").read()
    doc = json.loads(text)
    assert doc["format"] == "harmonicvesicle.kernel/1"
    assert keys.canonical_sha256(doc["body"]) == doc["body_sha256"]
    assert keys.canonical_sha256(doc["inputs"]) == doc["input_sha256"] == TruncationKey(2).sha256()
    for word in ("numba", "njit", "import", "def ", "lambda:", "__"):
        assert word not in text
    assert not isinstance(k.module, types.ModuleType)
    for name in ("drift", "tension", "gradients", "drift_and_tension", "tension_of_rates", "area", "energy"):
        assert not hasattr(k.module, name)
    for name in ("mode_table", "tables", "mobility", "strain_coefficient", "AREA_CONSTANT", "ENERGY_CONSTANT"):
        assert hasattr(k.module, name)
    floats = [x for row in doc["body"]["cubic_coef"] for x in row] + doc["body"]["strain_value"]
    assert all(float(repr(x)) == x for x in floats)
    np.testing.assert_array_equal(k.tables[2], np.array(doc["body"]["cubic_coef"]))
    assert k.module.tables()[2] is not k.tables[2]                     # fresh arrays each call


# ------------------------------------------------------------------ kernel files are data, never code
def _tamper_kernel(path, case, marker):
    """Damage a cached kernel file in one of several ways (the marker file must never be created)."""
    doc = json.loads(open(path, encoding="utf-8").read())
    if case == "coefficient":                    # a plausible value, hash not updated
        doc["body"]["cubic_coef"][3][0] *= 1.5
    elif case == "mobility":
        doc["body"]["mobility"][0]["numerator"] = ["7/1"]
    elif case == "index_rehashed":               # a fresh hash does not make an out-of-range index acceptable
        doc["body"]["cubic_index"][-1][2] = 10 ** 6
        doc["body_sha256"] = keys.canonical_sha256(doc["body"])
    elif case == "stale_version_rehashed":
        doc["codegen_version"] = doc["inputs"]["codegen_version"] = "0.1.0"
        doc["input_sha256"] = keys.canonical_sha256(doc["inputs"])
    if case == "python_source":
        open(path, "w").write(f"open({str(marker)!r}, 'w').write('ran')\nN_MODES = 5\n")
    elif case == "pickle":
        class Payload:
            def __reduce__(self):
                return (open, (str(marker), "w"))
        open(path, "wb").write(pickle.dumps({"format": "harmonicvesicle.kernel/1", "body": Payload()}))
    elif case == "truncated":
        data = open(path, "rb").read()
        open(path, "wb").write(data[: len(data) // 3])
    else:
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(doc, fh)


@pytest.mark.parametrize("case, reason", [
    ("coefficient", "body_sha256"), ("mobility", "body_sha256"), ("index_rehashed", "index outside"),
    ("stale_version_rehashed", "stale"), ("python_source", "not valid JSON"), ("pickle", "not valid JSON"),
    ("truncated", "not valid JSON"),
])
def test_tampered_kernel_is_rejected_and_regenerated_by_kernel_for(tmp_path, monkeypatch, case, reason):
    """A cached kernel that fails verification (a changed coefficient, a malformed table with a fresh hash,
    a stale version, Python code or a pickle at its path, a truncated file) is refused by find_kernel with
    a KernelError naming the file and the reason; harmonicvesicle.kernels.cache.kernel_for then regenerates it:
    emit replaces the bad file by the genuine one (not reused as 'identical'), and nothing in the bad
    file ran (no code executed, nothing unpickled)."""
    from harmonicvesicle.kernels.cache import kernel_for

    key = TruncationKey(2)
    d = str(tmp_path / "cache")
    path = emit(key, d)
    genuine = open(path, "rb").read()
    ref = load_kernel(path, key)
    marker = tmp_path / "payload_ran"
    _tamper_kernel(path, case, marker)
    assert open(path, "rb").read() != genuine

    def refuse(*a, **k):
        raise AssertionError("pickle used by the kernel loader")

    for name in ("load", "loads", "Unpickler"):
        monkeypatch.setattr(pickle, name, refuse)
    with pytest.raises(KernelError, match=reason) as err:
        find_kernel(key, d)
    assert path in str(err.value)
    k = kernel_for(key, d)
    assert not marker.exists()
    assert k.path == path and open(path, "rb").read() == genuine
    for a, b in zip(k.tables, ref.tables):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(k.module.mobility(2.0), ref.module.mobility(2.0))
    assert [f for f in os.listdir(d) if f.startswith(".tmp")] == []
    assert find_kernel(key, d).inputs == ref.inputs


def test_python_kernel_left_in_cache_is_never_run(tmp_path):
    """A .py file in the cache (an old-format kernel under the key's former name, or any module) is never
    imported or run: kernels are only ever read from the key's .json path."""
    from harmonicvesicle.kernels.cache import kernel_for

    key = TruncationKey(2)
    d = tmp_path / "cache"
    d.mkdir()
    marker = tmp_path / "module_ran"
    code = f"open({str(marker)!r}, 'w').write('ran')\n"
    stem = key.file_name()[: -len(".json")]
    for name in (stem + ".py", "hvkernel.py", "codegen.py", "numpy.py", "sitecustomize.py"):
        (d / name).write_text(code)
    (d / "__pycache__").mkdir()
    with pytest.raises(KernelError, match="no kernel"):
        find_kernel(key, str(d))
    k = kernel_for(key, str(d))
    assert k.path == str(d / key.file_name())
    assert not marker.exists()
    assert not [m for m in list(sys.modules.values())
                if str(getattr(m, "__file__", None) or "").startswith(str(d))]


def test_loading_a_kernel_imports_and_executes_nothing_from_the_cache(tmp_path, monkeypatch):
    """load_kernel adds no module to sys.modules (so none from the cache directory), leaves sys.path alone,
    and never calls exec/eval/compile, the import machinery on a file location, or pickle."""
    import builtins
    import importlib.util

    import harmonicvesicle.model.spectral  # noqa: F401  (the library's own imports happen before the check)

    d = str(tmp_path / "cache")
    path = emit(TruncationKey(3), d)
    load_kernel(path)                              # warm: any lazily imported library module

    def refuse(name):
        def f(*a, **k):
            raise AssertionError(f"{name} called while loading a kernel")
        return f

    before, path_before = dict(sys.modules), list(sys.path)
    with monkeypatch.context() as m:
        m.setattr(importlib.util, "spec_from_file_location", refuse("spec_from_file_location"))
        m.setattr(importlib.util, "module_from_spec", refuse("module_from_spec"))
        for name in ("load", "loads", "Unpickler"):
            m.setattr(pickle, name, refuse(f"pickle.{name}"))
        for name in ("exec", "eval", "compile"):
            m.setattr(builtins, name, refuse(name))
        k = load_kernel(path)
    assert set(sys.modules) == set(before) and sys.path == path_before
    assert not [n for n, mod in sys.modules.items()
                if n.startswith("hvkernel") or str(getattr(mod, "__file__", None) or "").startswith(d)]
    assert k.module.N_MODES == len(k.modes) == 12


def test_runtime_loader_has_no_code_loading_calls():
    """The loader's source uses no importlib, exec/eval/compile, pickle/marshal or np.load: a kernel is
    parsed with json only."""
    tree = ast.parse(open(os.path.join(REPO, "harmonicvesicle", "kernels", "loader.py"), encoding="utf-8").read())
    banned_modules = {"importlib", "pickle", "marshal", "shelve", "dill", "runpy", "imp", "zipimport"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            assert not {a.name.split(".")[0] for a in node.names} & banned_modules
        if isinstance(node, ast.ImportFrom):
            assert (node.module or "").split(".")[0] not in banned_modules
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name):
                assert f.id not in {"exec", "eval", "compile", "__import__", "open_code"}, f.id
            elif isinstance(f, ast.Attribute):
                owner = f.value.id if isinstance(f.value, ast.Name) else ""
                assert f.attr not in {"exec", "eval", "exec_module", "import_module", "load", "loadtxt",
                                      "fromfile", "__import__"} and (f.attr != "compile" or owner == "re"), f.attr


# ------------------------------------------------------------------ couplings cache
@pytest.fixture
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("HARMONICVESICLE_CACHE", str(d))
    return d


MODES = mode_table(4)


def _reference():
    return cubic_couplings(MODES, use_disk_cache=False)


def _rewrite(path, doc, fix_hash):
    if fix_hash:
        body = {k: v for k, v in doc.items() if k != "content_sha256"}
        doc["content_sha256"] = hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":"))
                                               .encode()).hexdigest()
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh)


def _assert_good_file(path):
    doc = json.loads(open(path, encoding="utf-8").read())
    assert doc["format"] == basis.COUPLINGS_FORMAT and doc["source_sha256"] == source_digest()
    assert doc["modes"] == [[m.l, m.m] for m in MODES]
    body = {k: v for k, v in doc.items() if k != "content_sha256"}
    assert hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest() \
        == doc["content_sha256"]
    assert basis.read_couplings_cache(path, MODES) == _reference()


def test_couplings_cache_is_verified_json(cache, monkeypatch):
    """The table is written as JSON (sign, q = "num/den", pi exponent "num/den") with the sha256 of its
    canonical content, the mode list and the source digest; a second call reads it without recomputing."""
    ref = _reference()
    assert cubic_couplings(MODES) == ref
    path = couplings_cache_path(MODES)
    assert os.path.dirname(path) == str(cache / "couplings") and path.endswith(".json")
    assert source_digest()[:12] in os.path.basename(path)
    _assert_good_file(path)
    row = json.loads(open(path).read())["table"][0]
    assert row[4].count("/") == 1 and row[5] == "-1/2"

    def no_compute(modes):
        raise AssertionError("recomputed although the cache file is valid")

    monkeypatch.setattr(basis, "_compute_cubic_couplings", no_compute)
    assert cubic_couplings(MODES) == ref
    assert [f for f in os.listdir(cache / "couplings") if f.startswith(".tmp")] == []


def _tamper_coefficient(doc):
    row = doc["table"][5]
    q = Fraction(row[4]) * 4                    # another well-formed surd: twice the coefficient
    row[4] = f"{q.numerator}/{q.denominator}"


@pytest.mark.parametrize("case", ["coefficient", "sign", "dropped_entry", "modes", "sources", "format",
                                  "forbidden_triple_rehashed", "unreduced_fraction_rehashed",
                                  "pi_exponent_rehashed", "bool_index_rehashed", "not_json", "truncated"])
def test_tampered_couplings_file_is_detected_and_regenerated(cache, case):
    """A couplings file that fails verification is ignored, the table recomputed (equal to the exact one)
    and the file rewritten correctly. Changing a value without fixing content_sha256 is caught by the hash;
    a file from other modes/sources/format is caught even with a fixed hash; so are ill-formed entries
    (a triple the selection rules forbid, an unreduced fraction, a wrong pi exponent, a bool index).
    A plausible value with a recomputed hash cannot be told from a genuine file by a self-carried hash:
    the cache directory must be trusted for that (codegen/NOTES.md)."""
    cubic_couplings(MODES)
    path = couplings_cache_path(MODES)
    doc = json.loads(open(path).read())
    fix = case.endswith("_rehashed") or case in ("modes", "sources", "format")
    if case == "coefficient":
        _tamper_coefficient(doc)
    elif case == "sign":
        doc["table"][3][3] *= -1
    elif case == "dropped_entry":
        del doc["table"][7]
    elif case == "modes":
        doc["modes"][0] = [2, 2]
    elif case == "sources":
        doc["source_sha256"] = "0" * 64
    elif case == "format":
        doc["format"] = "harmonicvesicle.gaunt/0"
    elif case == "forbidden_triple_rehashed":
        forbidden = [0, 0, MODES.index(Mode(3, 0))]              # (2,-2)^2 (3,0): odd degree sum
        assert tuple(forbidden) not in _reference()
        doc["table"] = sorted(doc["table"] + [forbidden + [1, "1/7", "-1/2"]], key=lambda r: r[:3])
    elif case == "unreduced_fraction_rehashed":
        num, den = (int(x) for x in doc["table"][2][4].split("/"))
        doc["table"][2][4] = f"{2 * num}/{2 * den}"
    elif case == "pi_exponent_rehashed":
        doc["table"][2][5] = "-1/3"
    elif case == "bool_index_rehashed":
        row = next(r for r in doc["table"] if r[0] == 1)
        row[0] = True
    if case == "not_json":
        open(path, "w").write("{not json")
    elif case == "truncated":
        data = open(path, "rb").read()
        open(path, "wb").write(data[: len(data) // 2])
    else:
        _rewrite(path, doc, fix)
    assert basis.read_couplings_cache(path, MODES) is None
    assert cubic_couplings(MODES) == _reference()
    _assert_good_file(path)


def test_pickle_in_couplings_cache_is_never_unpickled(cache, monkeypatch, tmp_path):
    """A pickle at the cache path (or at the old .pkl path) is never unpickled: its payload does not run,
    the table is recomputed and the file replaced by verified JSON."""
    marker = tmp_path / "payload_ran"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    blob = pickle.dumps({"modes": [(m.l, m.m) for m in MODES], "table": Payload()})

    def refuse(*a, **k):
        raise AssertionError("pickle used by the couplings cache")

    for name in ("load", "loads", "Unpickler"):
        monkeypatch.setattr(pickle, name, refuse)
    path = couplings_cache_path(MODES)
    os.makedirs(os.path.dirname(path))
    tag = hashlib.sha256(repr([(m.l, m.m) for m in MODES]).encode()).hexdigest()[:20]
    for p in (path, os.path.join(os.path.dirname(path), f"gaunt_{tag}.pkl")):
        with open(p, "wb") as fh:
            fh.write(blob)
    assert cubic_couplings(MODES) == _reference()
    assert not marker.exists()
    _assert_good_file(path)


def test_no_codegen_module_uses_pickle():
    """No cache in codegen is a pickle (nor marshal/shelve/np.load with pickles)."""
    for name in sorted(os.listdir(CODEGEN_DIR)):
        if not name.endswith(".py"):
            continue
        tree = ast.parse(open(os.path.join(CODEGEN_DIR, name), encoding="utf-8").read())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                assert not {a.name.split(".")[0] for a in node.names} & {"pickle", "marshal", "shelve", "dill"}, name
            if isinstance(node, ast.ImportFrom):
                assert (node.module or "").split(".")[0] not in {"pickle", "marshal", "shelve", "dill"}, name
            if isinstance(node, ast.keyword):
                assert node.arg != "allow_pickle", name


def test_couplings_cache_write_is_atomic(cache, monkeypatch):
    """If the final rename fails nothing is left behind (no partial file, no temporary), the table is
    still returned; a later call writes the file."""
    real_replace = os.replace

    def fail(src, dst):
        raise OSError("simulated")

    monkeypatch.setattr(basis.os, "replace", fail)
    assert cubic_couplings(MODES) == _reference()
    path = couplings_cache_path(MODES)
    assert not os.path.exists(path)
    assert [f for f in os.listdir(os.path.dirname(path)) if f.startswith(".tmp")] == []
    monkeypatch.setattr(basis.os, "replace", real_replace)
    assert cubic_couplings(MODES) == _reference()
    _assert_good_file(path)
