"""Hostile files: every file reader either returns a valid object or raises one clear error.

The contract (issue 9): a reader given any bytes returns a usable object, or raises ValueError /
FileNotFoundError (or the project's subclasses ScenarioError, BvhError) with a one-line message that
names the file and says what was wrong. Nothing else escapes (KeyError, TypeError, struct.error,
UnicodeDecodeError, JSONDecodeError, OSError from h5py, MemoryError, RecursionError, ...), nothing
hangs (the hypothesis deadline), nothing is written, and no code in a file runs (pickles are refused).

Hypothesis runs derandomized (a fixed seed) so that a failure reproduces on every machine.
"""

from __future__ import annotations

import copy
import datetime as dt
import functools
import json
import pickle
import re
import shutil
import struct
import tempfile
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from proxemo_sim.gait.bvh import BvhError, BvhMotion, load_bvh, save_bvh
from proxemo_sim.gait.dataset import Gait, load_emotion_gait, load_params, synthesize_gaits, write_emotion_gait
from proxemo_sim.gait.views import yup_to_zup
from proxemo_sim.paths import policy_dir, scenario_dir
from proxemo_sim.proxemo.classifier import EmotionClassifier, load_classifier
from proxemo_sim.proxemo.classify import Walk, load_walk
from proxemo_sim.sim.scenario import Scenario, ScenarioError, load_scenario

torch.set_num_threads(1)

ALLOWED_ERRORS = (ValueError, FileNotFoundError, ScenarioError, BvhError)
REPO = Path(__file__).resolve().parents[1]

FUZZ = settings(max_examples=60, deadline=4000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                       HealthCheck.data_too_large, HealthCheck.filter_too_much])
SLOW_FUZZ = settings(FUZZ, max_examples=25, deadline=15000)


@contextmanager
def fresh_dir():
    """A new empty folder per hypothesis example (tmp_path is shared by all examples of a test)."""
    folder = Path(tempfile.mkdtemp(prefix="hostile-"))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def read_or_error(read, *names: str | Path):
    """The result of ``read()``, or None when it raised an allowed error that names one of ``names``
    on one line and says more than the name. Any other exception propagates and fails the test."""
    try:
        return read()
    except ALLOWED_ERRORS as exc:
        message = str(exc)
        assert type(exc) in ALLOWED_ERRORS, f"{type(exc).__name__} escaped: {message}"
        assert "\n" not in message, f"a multi-line message: {message!r}"
        hits = [str(n) for n in names if str(n) in message]
        assert hits, f"the message does not name {[str(n) for n in names]}: {message}"
        assert len(message) > len(max(hits, key=len)) + 10, f"the message does not say what was wrong: {message}"
        return None


def listing(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# ------------------------------------------------------------------------------------------ value mutation

def deep_list(depth: int) -> list:
    out: list = []
    for _ in range(depth):
        out = [out]
    return out


PLAUSIBLE = st.one_of(st.floats(-10.0, 10.0), st.integers(0, 8), st.lists(st.floats(-6.0, 6.0), min_size=2, max_size=2))
SCALARS = st.one_of(
    PLAUSIBLE, PLAUSIBLE,  # values of the right kind, so that mutated files also reach the deeper checks
    st.booleans(),
    st.integers(-(2 ** 70), 2 ** 70),
    st.sampled_from([0, -1, 1, 2, 3, 4, 10 ** 6, 2 ** 63, -(2 ** 63), 10 ** 30]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e308, -1e-320, 0.0, -0.0]),
    st.text(alphabet=st.characters(exclude_categories=("Cs",)), max_size=8),
)
JSON_VALUES = st.one_of(
    SCALARS, st.none(),
    st.lists(st.one_of(st.integers(-5, 5), st.floats(allow_nan=True), st.text(max_size=3), st.none()), max_size=5),
    st.dictionaries(st.text(max_size=4), st.one_of(st.integers(-3, 3), st.text(max_size=3)), max_size=3),
    st.sampled_from([deep_list(50), [[1.0, 2.0]], {"a": {"b": {}}}, ["fast"], {}]),
)
TOML_VALUES = st.one_of(
    SCALARS, st.datetimes(), st.dates(),
    st.lists(st.one_of(st.integers(-5, 5), st.floats(allow_nan=True), st.text(max_size=3)), max_size=5),
    st.dictionaries(st.text(max_size=4), st.one_of(st.integers(-3, 3), st.text(max_size=3)), max_size=3),
    st.sampled_from([deep_list(50), [[1.0, 2.0]], {"a": {"b": {}}}, [{}], {}]),
)


@st.composite
def mutated(draw, base, values):
    """``base`` (nested dicts and lists) with 1-3 random edits: a value replaced, a key or item deleted, an
    unknown key or item added, at any depth."""
    data = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        node = data
        while True:
            keys = list(node) if isinstance(node, dict) else list(range(len(node)))
            key = draw(st.sampled_from(keys)) if keys else None
            # Mostly go deeper: the nested fields are where the interesting checks are.
            if key is not None and isinstance(node[key], (dict, list)) and draw(st.integers(0, 3)):
                node = node[key]
                continue
            action = draw(st.sampled_from(["replace", "replace", "delete", "add"])) if keys else "add"
            value = copy.deepcopy(draw(values))  # later edits must not change the strategy's own constants
            if action == "add":
                if isinstance(node, dict):
                    node[draw(st.text(min_size=1, max_size=6))] = value
                else:
                    node.append(value)
            elif action == "delete":
                del node[key]
            else:
                node[key] = value
            break
    return data


def _toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped, the rest kept as is."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if v != v:
            return "nan"
        if v in (float("inf"), -float("inf")):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, (dt.date, dt.datetime)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_string(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def toml_text(data: dict) -> str:
    """TOML for nested dicts and lists, every table inline (enough for mutated scenarios)."""
    return "".join(f"{_toml_string(k)} = {_toml_value(v)}\n" for k, v in data.items())


# ---------------------------------------------------------------------------------------------- scenarios

def _scenario_data(name: str) -> dict:
    import tomllib

    return tomllib.loads((scenario_dir() / f"{name}.toml").read_text())


SCENARIOS = {name: _scenario_data(name) for name in ("social_nav", "doorway")}


def _finite_numbers(obj) -> bool:
    if isinstance(obj, float):
        return np.isfinite(obj)
    if isinstance(obj, (tuple, list)):
        return all(_finite_numbers(x) for x in obj)
    if isinstance(obj, dict):
        return all(_finite_numbers(x) for x in obj.values())
    if hasattr(obj, "__dataclass_fields__"):
        return all(_finite_numbers(getattr(obj, f)) for f in obj.__dataclass_fields__)
    return True


def check_scenario_file(path: Path) -> None:
    result = read_or_error(lambda: load_scenario(path), path)
    if result is not None:
        assert isinstance(result, Scenario) and _finite_numbers(result)
        assert all(isinstance(g.count, int) and 0 <= g.count <= 64 for g in result.pedestrians)
    return result


def test_the_toml_writer_of_these_tests_round_trips():
    import tomllib

    for data in SCENARIOS.values():
        assert tomllib.loads(toml_text(data)) == data
    odd = {"k\u00e9y \"q\"": "\x00\x7f\\ \U0001f600", "n": [float("inf"), -0.5, 2 ** 70],
           "d": {"t": dt.date(2020, 1, 2)}}
    assert tomllib.loads(toml_text(odd)) == odd


@FUZZ
@given(st.binary(max_size=3000))
@example(b"\xff\xfe name = 1")
@example(b"a = " + b"[" * 3000 + b"]" * 3000)
@example(b"a = " + b"{x = " * 1500 + b"1" + b"}" * 1500)
def test_scenario_random_bytes(data):
    with fresh_dir() as folder:
        path = folder / "s.toml"
        path.write_bytes(data)
        check_scenario_file(path)


@FUZZ
@given(st.sampled_from(sorted(SCENARIOS)), st.floats(0.0, 1.0))
def test_scenario_truncated(name, fraction):
    text = (scenario_dir() / f"{name}.toml").read_bytes()
    with fresh_dir() as folder:
        path = folder / "s.toml"
        path.write_bytes(text[: int(fraction * len(text))])
        check_scenario_file(path)


@FUZZ
@given(st.data())
def test_scenario_mutated_fields(data):
    base = SCENARIOS[data.draw(st.sampled_from(sorted(SCENARIOS)))]
    with fresh_dir() as folder:
        path = folder / "s.toml"
        path.write_text(toml_text(data.draw(mutated(base, TOML_VALUES))))
        check_scenario_file(path)


# -------------------------------------------------------------------------------------------------- BVH

@functools.lru_cache(maxsize=1)
def walk_gaits() -> tuple[Gait, ...]:
    return tuple(synthesize_gaits(1, seed=4, n_frames=90)[0])  # one 3 s walk per emotion, y up


@functools.lru_cache(maxsize=1)
def base_bvh() -> str:
    with fresh_dir() as folder:
        save_bvh(folder / "w.bvh", yup_to_zup(walk_gaits()[0].joints[:8]), 30.0)
        return (folder / "w.bvh").read_text()


BVH_TOKENS = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e309", "1e-320", "-1", "0", "6", "7", "99999999999999999999",
                     "1_0", "0x10", "{", "}", "JOINT", "ROOT", "End", "Site", "OFFSET", "CHANNELS", "MOTION",
                     "HIERARCHY", "Frames:", "Frame", "Time:", "Xrotation", "Xposition", "1e300", "\x00", "é"]),
    st.text(max_size=6),
    st.floats().map(repr),
)


@st.composite
def mutated_bvh(draw) -> str:
    lines = base_bvh().splitlines()
    motion = lines.index("MOTION")
    for _ in range(draw(st.integers(1, 3))):
        # The hierarchy, the MOTION header or the frames, so that each part gets its share of edits.
        low, high = draw(st.sampled_from([(0, motion - 1), (motion, motion + 2), (motion + 3, len(lines) - 1)]))
        i = min(draw(st.integers(low, high)), len(lines) - 1)
        parts = lines[i].split()
        action = draw(st.sampled_from(["replace", "delete", "insert", "drop line", "repeat line", "scale"]))
        numeric = [j for j, p in enumerate(parts) if re.fullmatch(r"-?\d+\.\d+", p)]
        if action == "scale" and numeric:  # a plausible edit: the file stays valid more often than not
            j = draw(st.sampled_from(numeric))
            parts[j] = f"{float(parts[j]) * draw(st.floats(-3.0, 3.0)):.6f}"
            lines[i] = " ".join(parts)
        elif action in ("replace", "delete") and parts:
            j = draw(st.integers(0, len(parts) - 1))
            if action == "replace":
                parts[j] = draw(BVH_TOKENS)
            else:
                del parts[j]
            lines[i] = " ".join(parts)
        elif action == "insert":
            parts.insert(draw(st.integers(0, len(parts))), draw(BVH_TOKENS))
            lines[i] = " ".join(parts)
        elif action == "drop line":
            del lines[i]
        else:
            lines.insert(i, lines[i])
    return "\n".join(lines) + "\n"


def check_bvh_file(path: Path) -> None:
    result = read_or_error(lambda: load_bvh(path), path)
    if result is not None:
        assert isinstance(result, BvhMotion)
        assert result.joints.ndim == 3 and result.joints.shape[1:] == (16, 3) and len(result.joints) >= 1
        assert np.isfinite(result.joints).all() and np.isfinite(result.fps) and result.fps > 0
    return result


def test_the_base_bvh_loads():
    with fresh_dir() as folder:
        (folder / "w.bvh").write_text(base_bvh())
        assert load_bvh(folder / "w.bvh").joints.shape == (8, 16, 3)


def _nested_bvh(depth: int) -> str:
    opening = "".join(f"JOINT j{i} {{ OFFSET 0 1 0 CHANNELS 3 Xrotation Yrotation Zrotation\n" for i in range(depth))
    return ("HIERARCHY\nROOT r { OFFSET 0 0 0 CHANNELS 3 Xposition Yposition Zposition\n" + opening
            + "}\n" * (depth + 1) + f"MOTION\nFrames: 1\nFrame Time: 0.03\n{' '.join(['0'] * (3 + 3 * depth))}\n")


@FUZZ
@given(st.binary(max_size=3000))
@example(_nested_bvh(3000).encode())
@example(base_bvh().replace("Frame Time: 0.0333333333", "Frame Time: 1e-320").encode())
@example(base_bvh().replace("Frame Time: 0.0333333333", "Frame Time: 1e300").encode())
@example(re.sub(r"OFFSET \S+", "OFFSET 1e308", base_bvh()).encode())
@example(base_bvh().replace("Frames: 8", "Frames: 100000000000000000000").encode())
def test_bvh_random_bytes(data):
    with fresh_dir() as folder:
        path = folder / "w.bvh"
        path.write_bytes(data)
        check_bvh_file(path)


@FUZZ
@given(st.floats(0.0, 1.0))
def test_bvh_truncated(fraction):
    text = base_bvh().encode()
    with fresh_dir() as folder:
        path = folder / "w.bvh"
        path.write_bytes(text[: int(fraction * len(text))])
        check_bvh_file(path)


@FUZZ
@given(mutated_bvh())
def test_bvh_mutated_tokens(text):
    with fresh_dir() as folder:
        path = folder / "w.bvh"
        path.write_text(text, encoding="utf-8", errors="surrogateescape")
        check_bvh_file(path)


@FUZZ
@given(JSON_VALUES | st.dictionaries(st.sampled_from(["root", "head", "l_foot", "x"]), JSON_VALUES, max_size=3))
def test_bvh_mapping_argument(mapping):
    with fresh_dir() as folder:
        path = folder / "w.bvh"
        path.write_text(base_bvh())
        try:
            result = load_bvh(path, mapping=mapping)
        except ValueError as exc:
            assert type(exc) is ValueError and "mapping" in str(exc), str(exc)
        else:
            assert np.isfinite(result.joints).all()


# ------------------------------------------------------------------------------------- Emotion-Gait h5

GAIT_SHAPES = st.sampled_from([(3, 48), (2, 16, 3), (0, 48), (3, 47), (), (48,), (1, 48, 1), (2, 3, 16), (1, 0)])
GAIT_DTYPES = st.sampled_from(["<f4", "<f8", ">f8", "<f2", "<i4", "|u1", "|b1", "<c8", "|S4"])


def _write_item(draw, h5: h5py.File, key: str, kind: str, array_of) -> None:
    if kind == "array":
        h5.create_dataset(key, data=array_of(draw))
    elif kind == "group":
        h5.create_group(key).create_dataset("x", data=np.zeros((2, 48), np.float32))
    elif kind == "dangling":
        h5[key] = h5py.SoftLink("/nowhere")
    elif kind == "external":
        h5[key] = h5py.ExternalLink("missing_file.h5", "/x")
    elif kind == "huge":  # declared huge, nothing stored: reading it would allocate gigabytes
        h5.create_dataset(key, shape=(10 ** 9, 48), dtype="<f4", chunks=(1, 48))
    elif kind == "compound":
        h5.create_dataset(key, data=np.zeros((2, 48), dtype=[("a", "<f4"), ("b", "<i2")]))
    elif kind == "vlen":
        h5.create_dataset(key, data=np.array(["abc", "de"], dtype=h5py.string_dtype()))
    elif kind == "empty":
        h5.create_dataset(key, data=h5py.Empty("f"))


def _gait_array(draw) -> np.ndarray:
    return draw(hnp.arrays(draw(GAIT_DTYPES), draw(GAIT_SHAPES)))


def _label_array(draw) -> np.ndarray:
    dtype = draw(st.sampled_from(["<i8", "<u8", "<f8", "|b1", "|S2", "<c8"]))
    return draw(hnp.arrays(dtype, draw(st.sampled_from([(), (1,), (2,), (0,), (1, 1)]))))


@st.composite
def emotion_gait_files(draw, folder: Path) -> tuple[Path, Path]:
    features, labels = folder / "features.h5", folder / "labels.h5"
    good = walk_gaits()
    with h5py.File(features, "w") as f, h5py.File(labels, "w") as g:
        for i in range(draw(st.integers(0, 3))):
            key = f"{i:03d}_gait"
            kind = draw(st.sampled_from(["good", "array", "group", "dangling", "external", "huge", "compound",
                                         "vlen", "empty"]))
            if kind == "good":
                f.create_dataset(key, data=good[i % 4].joints.reshape(-1, 48))
            else:
                _write_item(draw, f, key, kind, _gait_array)
            label = draw(st.sampled_from(["good", "array", "missing", "group", "dangling", "vlen", "empty"]))
            if label == "good":
                g.create_dataset(key, data=np.int64(draw(st.integers(-2, 5))))
            elif label != "missing":
                _write_item(draw, g, key, label, _label_array)
    return features, labels


def check_emotion_gait(features: Path, labels: Path) -> None:
    result = read_or_error(lambda: load_emotion_gait(features, labels), features, labels)
    if result is not None:
        assert isinstance(result, list) and result
        for gait in result:
            assert gait.joints.dtype == np.float32 and gait.joints.ndim == 3
            assert gait.joints.shape[1:] == (16, 3) and len(gait.joints) >= 1 and np.isfinite(gait.joints).all()
            assert isinstance(gait.label, int) and 0 <= gait.label < 4
    return result


@FUZZ
@given(st.data())
def test_emotion_gait_structures(data):
    with fresh_dir() as folder:
        features, labels = data.draw(emotion_gait_files(folder))
        before = listing(folder)
        check_emotion_gait(features, labels)
        walk = read_or_error(lambda: load_walk(features), features)
        if walk is not None:
            assert isinstance(walk, Walk) and np.isfinite(walk.joints).all() and walk.joints.shape[1:] == (16, 3)
        assert listing(folder) == before


@functools.lru_cache(maxsize=1)
def base_h5() -> tuple[bytes, bytes]:
    with fresh_dir() as folder:
        write_emotion_gait(folder / "ds", list(walk_gaits()[:2]))
        return (folder / "ds" / "features.h5").read_bytes(), (folder / "ds" / "labels.h5").read_bytes()


@FUZZ
@given(st.sampled_from(["features", "labels"]), st.one_of(st.floats(0.0, 1.0), st.binary(max_size=2000)),
       st.integers(0, 2 ** 32))
def test_emotion_gait_random_and_truncated_files(which, cut_or_bytes, flip):
    feats, labs = base_h5()
    original = feats if which == "features" else labs
    if isinstance(cut_or_bytes, float):
        broken = bytearray(original[: int(cut_or_bytes * len(original))])
        if broken and flip % 3 == 0:  # also flip one byte somewhere
            broken[flip % len(broken)] ^= 0xFF
        broken = bytes(broken)
    else:
        broken = cut_or_bytes
    with fresh_dir() as folder:
        features, labels = folder / "features.h5", folder / "labels.h5"
        features.write_bytes(broken if which == "features" else feats)
        labels.write_bytes(broken if which == "labels" else labs)
        check_emotion_gait(features, labels)


@FUZZ
@given(st.one_of(st.binary(max_size=500), JSON_VALUES.map(lambda v: json.dumps(v).encode())))
@example(b"[" * 100000)
@example(b"\xff\xfe{}")
def test_dataset_params_json(data):
    with fresh_dir() as folder:
        (folder / "params.json").write_bytes(data)
        result = read_or_error(lambda: load_params(folder), folder / "params.json")
        if result is not None:
            assert isinstance(result, dict) and all(isinstance(v, dict) for v in result.values())


# -------------------------------------------------------------------------------------------------- npy

NPY_DTYPES = st.sampled_from(["<f4", "<f8", ">f4", "<f2", "<i2", "<u8", "|b1", "<c16", "<U2", "<M8[s]", "<m8[s]"])
NPY_SHAPES = st.sampled_from([(80, 16, 3), (80, 48), (3, 16, 3), (0, 16, 3), (80, 16, 2), (), (5,), (2, 80, 16, 3)])


def check_walk(path: Path) -> None:
    walk = read_or_error(lambda: load_walk(path), path)
    if walk is not None:
        assert isinstance(walk, Walk) and walk.fps == 30.0
        assert walk.joints.ndim == 3 and walk.joints.shape[1:] == (16, 3) and np.isfinite(walk.joints).all()
    return walk


@st.composite
def perturbed_walks(draw) -> np.ndarray:
    """A real walk (y up, metres) cut, cast and with a few values replaced: often still a valid walk."""
    walk = walk_gaits()[draw(st.integers(0, 3))].joints.astype(np.float64)
    start = draw(st.integers(0, len(walk) - 1))
    walk = walk[start:start + draw(st.integers(1, len(walk)))].copy()
    for _ in range(draw(st.integers(0, 3))):
        index = tuple(draw(st.integers(0, n - 1)) for n in walk.shape)
        walk[index] = draw(st.floats(allow_nan=True, allow_infinity=True) | st.floats(-3.0, 3.0))
    if draw(st.booleans()):
        walk = walk.reshape(len(walk), 48)
    with np.errstate(all="ignore"):
        return walk.astype(draw(st.sampled_from(["<f8", "<f4", ">f8", "<f2", "<i8"])))


@FUZZ
@given(st.one_of(hnp.arrays(NPY_DTYPES, NPY_SHAPES), perturbed_walks(), perturbed_walks(),
                 st.just(np.array([{"a": 1}, None], dtype=object)),
                 st.just(np.zeros((80, 16, 3), dtype=[("x", "<f4")]))))
def test_npy_arrays_of_any_dtype_and_shape(array):
    with fresh_dir() as folder:
        path = folder / "walk.npy"
        with open(path, "wb") as f:
            np.lib.format.write_array(f, array, allow_pickle=True)
        check_walk(path)


def _npy_header(shape_text: str) -> bytes:
    header = "{'descr': '<f8', 'fortran_order': False, 'shape': " + shape_text + ", }"
    header += " " * (117 - len(header)) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin-1")


@FUZZ
@given(st.one_of(st.binary(max_size=2000), st.floats(0.0, 1.0)))
@example(b"")
@example(_npy_header("(10000000000000, 16, 3)") + b"\0" * 64)
@example(_npy_header("(-5, 16, 3)") + b"\0" * 64)
@example(_npy_header("(2, 16, 3") + b"\0" * 64)
@example(b"\x93NUMPY\x01\x00\xff\xff" + b"{" * 300)
@example(b"PK\x03\x04" + b"\0" * 100)
def test_npy_random_truncated_and_lying_headers(data):
    good = yup_to_zup(walk_gaits()[0].joints)
    with fresh_dir() as folder:
        path = folder / "walk.npy"
        if isinstance(data, float):
            np.save(path, good)
            whole = path.read_bytes()
            data = whole[: int(data * len(whole))]
        path.write_bytes(data)
        check_walk(path)


@FUZZ
@given(st.binary(max_size=600), st.sampled_from([".npy", ".h5", ".bvh", ".hdf5", ".txt", ""]))
@example(b"", ".npy")
def test_classify_cli_reports_bad_files_on_one_line(data, suffix):
    from proxemo_sim.cli import main

    with fresh_dir() as folder:
        path = folder / f"walk{suffix}"
        path.write_bytes(data)
        import contextlib
        import io

        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(["classify", str(path)])
        assert code == 2
        lines = err.getvalue().splitlines()
        assert len(lines) == 1 and lines[0].startswith("proxemo-sim classify: error: ") and str(path) in lines[0]
        assert listing(folder) == {path.name: data}


# ------------------------------------------------------------------------------- ProxEmo model folders

def _model_copy(folder: Path, name: str = "fast") -> Path:
    out = folder / "model"
    out.mkdir()
    for file in ("config.json", "model.safetensors"):
        shutil.copy(policy_dir() / "proxemo" / name / file, out / file)
    return out


def check_model_folder(model_dir: Path) -> None:
    before = listing(model_dir)
    clf = read_or_error(lambda: load_classifier(model_dir), model_dir)
    if clf is not None:
        assert isinstance(clf, EmotionClassifier)
        assert all(torch.isfinite(t).all() for t in clf.model.state_dict().values() if t.is_floating_point())
        probs = clf.predict_proba(np.random.default_rng(0).normal(size=(2, clf.window, 16, 3)))
        assert probs.shape == (2, 4, clf.n_groups) and np.isfinite(probs).all()
        np.testing.assert_allclose(probs.reshape(2, -1).sum(axis=1), 1.0, rtol=1e-6)
    assert listing(model_dir) == before
    return clf


BASE_CONFIG = json.loads((policy_dir() / "proxemo" / "fast" / "config.json").read_text())


@FUZZ
@given(st.one_of(
    mutated({k: BASE_CONFIG[k] for k in ("model", "n_groups", "window", "emotions", "model_kwargs", "train")},
            JSON_VALUES).map(lambda d: json.dumps(d).encode()),
    st.binary(max_size=300),
    st.floats(0.0, 1.0).map(lambda f: json.dumps(BASE_CONFIG).encode()[: int(f * 2000)]),
))
@example(b"[" * 100000)
@example(json.dumps({**BASE_CONFIG, "n_groups": 10 ** 9}).encode())
@example(json.dumps({**BASE_CONFIG, "model_kwargs": {"per_group": 10 ** 7}}).encode())
@example(json.dumps({**BASE_CONFIG, "model": "lstm", "model_kwargs": {"hidden": 10 ** 7}}).encode())
@example(json.dumps({**BASE_CONFIG, "window": 10 ** 9}).encode())
@example(json.dumps({**BASE_CONFIG, "emotions": 5}).encode())
def test_model_config_json(config_bytes):
    with fresh_dir() as folder:
        model_dir = _model_copy(folder)
        (model_dir / "config.json").write_bytes(config_bytes)
        check_model_folder(model_dir)


@functools.lru_cache(maxsize=1)
def base_weights() -> dict[str, torch.Tensor]:
    from safetensors.torch import load_file

    return load_file(str(policy_dir() / "proxemo" / "fast" / "model.safetensors"))


@st.composite
def mutated_tensors(draw) -> dict[str, torch.Tensor]:
    tensors = dict(base_weights())
    for _ in range(draw(st.integers(1, 2))):
        key = draw(st.sampled_from(sorted(tensors)))
        action = draw(st.sampled_from(["drop", "add", "reshape", "dtype", "nan", "inf", "rename"]))
        t = tensors[key]
        if action == "drop":
            del tensors[key]
        elif action == "add":
            tensors[key + ".extra"] = torch.zeros(3)
        elif action == "rename":
            tensors[key.upper()] = tensors.pop(key)
        elif action == "reshape":
            tensors[key] = torch.zeros(draw(st.lists(st.integers(0, 5), max_size=4)))
        elif action == "dtype":
            dtype = draw(st.sampled_from([torch.int32, torch.int64, torch.float16, torch.float64, torch.bool,
                                          torch.uint8, torch.bfloat16]))
            tensors[key] = t.to(dtype)
        elif t.is_floating_point() and t.numel():
            t = t.clone()
            t.view(-1)[draw(st.integers(0, t.numel() - 1))] = float("nan") if action == "nan" else float("inf")
            tensors[key] = t
        if not tensors:
            break
    return tensors


def _safetensors_with_header(header: dict, data: bytes) -> bytes:
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + data


@functools.lru_cache(maxsize=1)
def base_safetensors_header() -> tuple[dict, bytes]:
    raw = (policy_dir() / "proxemo" / "fast" / "model.safetensors").read_bytes()
    n = struct.unpack("<Q", raw[:8])[0]
    return json.loads(raw[8:8 + n]), raw[8 + n:]


@FUZZ
@given(st.data())
def test_model_weights(data):
    from safetensors.torch import save_file

    kind = data.draw(st.sampled_from(["tensors", "header", "bytes", "truncated"]))
    with fresh_dir() as folder:
        model_dir = _model_copy(folder)
        weights = model_dir / "model.safetensors"
        if kind == "tensors":
            save_file(data.draw(mutated_tensors()), str(weights))
        elif kind == "header":
            header, body = base_safetensors_header()
            weights.write_bytes(_safetensors_with_header(data.draw(mutated(header, JSON_VALUES)), body))
        elif kind == "bytes":
            weights.write_bytes(data.draw(st.binary(max_size=500)))
        else:
            raw = weights.read_bytes()
            weights.write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1))])
        check_model_folder(model_dir)


# ------------------------------------------------------------------------------------- pickles are never run

class _Payload:
    """Unpickling this object opens (creates) the marker file: proof that a pickle was run."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return open, (str(self.marker), "w")


def _pickle_payloads(marker: Path) -> dict[str, bytes]:
    plain = pickle.dumps(_Payload(marker), protocol=2)
    with fresh_dir() as folder:
        torch.save({"weight": _Payload(marker)}, folder / "t.pt")
        torch_zip = (folder / "t.pt").read_bytes()
        np.save(folder / "o.npy", np.array([_Payload(marker)], dtype=object), allow_pickle=True)
        npy = (folder / "o.npy").read_bytes()
    assert not marker.exists()
    return {"pickle": plain, "torch.save": torch_zip, "object .npy": npy}


@pytest.mark.parametrize("payload", ["pickle", "torch.save", "object .npy"])
def test_pickles_disguised_as_data_never_run(payload, tmp_path):
    marker = tmp_path / "ran"
    data = _pickle_payloads(marker)[payload]
    with fresh_dir() as folder:
        for suffix in (".npy", ".h5", ".bvh"):
            (folder / f"walk{suffix}").write_bytes(data)
            read_or_error(lambda s=suffix: load_walk(folder / f"walk{s}"), folder / f"walk{suffix}")
        (folder / "s.toml").write_bytes(data)
        read_or_error(lambda: load_scenario(folder / "s.toml"), folder / "s.toml")
        (folder / "features.h5").write_bytes(data)
        (folder / "labels.h5").write_bytes(data)
        read_or_error(lambda: load_emotion_gait(folder / "features.h5"), folder / "features.h5",
                      folder / "labels.h5")
        model_dir = _model_copy(folder)
        (model_dir / "model.safetensors").write_bytes(data)
        assert read_or_error(lambda: load_classifier(model_dir), model_dir) is None
    assert not marker.exists()


# ------------------------------------------------------------------------------------- source guard

FORBIDDEN = [
    (re.compile(r"^\s*(import|from)\s+(pickle|cPickle|dill|shelve|marshal|joblib)\b", re.M), "a pickle module"),
    (re.compile(r"\b(pickle|dill|marshal|joblib)\.loads?\("), "unpickling"),
    (re.compile(r"allow_pickle\s*=\s*True"), "np.load(allow_pickle=True)"),
    (re.compile(r"torch\.load\((?![^)]*weights_only\s*=\s*True)"), "torch.load without weights_only=True"),
    (re.compile(r"\bnp\.load\((?![^)]*allow_pickle\s*=\s*False)"), "np.load without allow_pickle=False"),
    (re.compile(r"\b(PPO|SAC|A2C|DQN|TD3|DDPG|BaseAlgorithm)\.load\(|load_from_zip_file"), "SB3's pickling .load"),
    (re.compile(r"\byaml\.(unsafe_)?load\("), "yaml.load"),
    (re.compile(r"(?<![\w.])(eval|exec)\("), "eval / exec"),
]


def forbidden_calls(text: str) -> list[str]:
    return [what for pattern, what in FORBIDDEN if pattern.search(text)]


def test_the_source_guard_catches_unsafe_loading():
    assert forbidden_calls("x = torch.load(path)\n") == ["torch.load without weights_only=True"]
    assert forbidden_calls("x = np.load(p, allow_pickle=True)\n") == ["np.load(allow_pickle=True)",
                                                                       "np.load without allow_pickle=False"]
    assert forbidden_calls("import pickle\n") == ["a pickle module"]
    assert forbidden_calls("m = PPO.load('a.zip')\n") == ["SB3's pickling .load"]
    assert forbidden_calls("torch.load(p, weights_only=True); np.load(p, allow_pickle=False)\n") == []


def test_no_reader_in_the_package_can_unpickle():
    offenders = {}
    for folder in ("proxemo_sim", "examples"):
        for path in sorted((REPO / folder).rglob("*.py")):
            found = forbidden_calls(path.read_text())
            if found:
                offenders[str(path.relative_to(REPO))] = found
    assert not offenders, offenders


def test_test_helpers_reject_escaping_errors():
    """read_or_error itself must fail on the errors the contract forbids (or these tests prove nothing)."""
    with pytest.raises(KeyError):
        read_or_error(lambda: {}["x"], "f")
    with pytest.raises(AssertionError):
        read_or_error(lambda: json.loads("{"), "f")  # a JSONDecodeError is a ValueError but not a clear one
    with pytest.raises(AssertionError):
        read_or_error(lambda: (_ for _ in ()).throw(ValueError("no file named here")), "data.h5")
    assert read_or_error(lambda: (_ for _ in ()).throw(ValueError("data.h5: 3 frames; expected 75")),
                         "data.h5") is None


# ------------------------------------------------------------------------------------------- RL agents

AGENT_POLICY = {"net_arch": [8], "features_extractor": "social",
                "features_extractor_kwargs": {"lidar_pool": 8, "lidar_clip": 5.0}}


@pytest.fixture(scope="module")
def agent_dir(tmp_path_factory):
    import gymnasium as gym

    from proxemo_sim.rl.agents import algorithm_class, save_agent
    from proxemo_sim.rl.features import policy_kwargs_from_json

    out = tmp_path_factory.mktemp("agent")
    env = gym.make("proxemo_sim/SocialNav-v1")
    model = algorithm_class("ppo")("MultiInputPolicy", env, policy_kwargs=policy_kwargs_from_json(AGENT_POLICY),
                                   n_steps=64, batch_size=64, device="cpu", seed=0)
    env.close()
    save_agent(model, out, "ppo", "proxemo_sim/SocialNav-v1", {}, AGENT_POLICY)
    return out


def _agent_copy(agent_dir: Path, folder: Path) -> Path:
    out = folder / "agent"
    shutil.copytree(agent_dir, out)
    return out


def check_agent_folder(folder: Path) -> None:
    from proxemo_sim.rl.agents import load_agent

    before = listing(folder)
    agent = read_or_error(lambda: load_agent(folder), folder)
    if agent is not None:
        space = agent.model.observation_space
        space.seed(0)
        action, _ = agent.predict(space.sample())
        assert action.shape == (2,) and np.isfinite(action).all()
    assert listing(folder) == before
    return agent


@SLOW_FUZZ
@given(st.one_of(
    mutated({"algo": "ppo", "env_id": "proxemo_sim/SocialNav-v1", "env_kwargs": {"observations": ["lidar", "goal"]},
             "policy_kwargs": AGENT_POLICY}, JSON_VALUES).map(lambda d: json.dumps(d).encode()),
    st.binary(max_size=200),
))
@example(json.dumps({"algo": "ppo", "env_id": "proxemo_sim/SocialNav-v1", "env_kwargs": {"observations": 5},
                     "policy_kwargs": AGENT_POLICY}).encode())
@example(json.dumps({"algo": "ppo", "env_id": "proxemo_sim/SocialNav-v1", "env_kwargs": {"lidar_beams": "x"},
                     "policy_kwargs": AGENT_POLICY}).encode())
@example(json.dumps({"algo": "ppo", "env_id": "proxemo_sim/SocialNav-v1", "env_kwargs": {},
                     "policy_kwargs": {"net_arch": [10 ** 7]}}).encode())
@example(json.dumps({"algo": "sac", "env_id": "proxemo_sim/SocialNav-v1", "env_kwargs": {},
                     "policy_kwargs": AGENT_POLICY}).encode())
@example(json.dumps({"algo": "ppo", "env_id": "proxemo_sim/SocialNav-v1", "env_kwargs": {"lidar_beams": 100_000},
                     "policy_kwargs": {"net_arch": [4096] * 8}}).encode())  # 350 bytes asking for ~13 GB
@example(json.dumps({"algo": "ppo", "env_id": "proxemo_sim/SocialNav-v1", "env_kwargs": {},
                     "policy_kwargs": {**AGENT_POLICY, "activation_fn": "os.system"}}).encode())
def test_agent_json(agent_dir, data):
    with fresh_dir() as folder:
        agent = _agent_copy(agent_dir, folder)
        (agent / "agent.json").write_bytes(data)
        check_agent_folder(agent)


@SLOW_FUZZ
@given(st.data())
def test_agent_weights(agent_dir, data):
    from safetensors.torch import load_file, save_file

    with fresh_dir() as folder:
        agent = _agent_copy(agent_dir, folder)
        weights = agent / "policy.safetensors"
        kind = data.draw(st.sampled_from(["tensors", "bytes", "truncated"]))
        if kind == "tensors":
            tensors = load_file(str(weights))
            key = data.draw(st.sampled_from(sorted(tensors)))
            action = data.draw(st.sampled_from(["drop", "reshape", "dtype", "nan"]))
            if action == "drop":
                del tensors[key]
            elif action == "reshape":
                tensors[key] = torch.zeros(data.draw(st.lists(st.integers(0, 4), max_size=3)))
            elif action == "dtype":
                tensors[key] = tensors[key].to(torch.float64)
            else:
                tensors[key] = torch.full_like(tensors[key], float("nan"))
            save_file(tensors, str(weights))
        elif kind == "bytes":
            weights.write_bytes(data.draw(st.binary(max_size=300)))
        else:
            raw = weights.read_bytes()
            weights.write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1))])
        check_agent_folder(agent)


def test_agent_env_id_never_imports_a_module(agent_dir, tmp_path, monkeypatch):
    """gymnasium imports ``module`` for an id written ``module:Env-v0``; an agent file must not get that far.
    Pickles disguised as the policy weights are refused without being run."""
    from proxemo_sim.rl.agents import load_agent

    marker = tmp_path / "imported"
    (tmp_path / "hostile_env_module.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    agent = _agent_copy(agent_dir, tmp_path)
    description = json.loads((agent / "agent.json").read_text())
    (agent / "agent.json").write_text(json.dumps({**description, "env_id": "hostile_env_module:Boom-v0"}))
    check_agent_folder(agent)
    assert not marker.exists()
    (agent / "agent.json").write_text(json.dumps(description))
    for data in _pickle_payloads(tmp_path / "ran").values():
        (agent / "policy.safetensors").write_bytes(data)
        assert read_or_error(lambda: load_agent(agent), agent) is None
    assert not (tmp_path / "ran").exists()


# --------------------------------------------------------------------------------- train-proxemo resume

def _train_cfg(data_dir: Path, out: Path, epochs: int):
    from proxemo_sim.proxemo.config import TrainConfig

    return TrainConfig(model="fast", data=str(data_dir), out=str(out), epochs=epochs, samples_per_epoch=16,
                       batch_size=16, split=(0.5, 0.25, 0.25), train_angles=[0.0, 180.0], test_angles=[90.0],
                       train_distances=[2.0], test_distances=[3.0], val_samples=4, checkpoint_every=1)


@pytest.fixture(scope="module")
def interrupted_run(tmp_path_factory):
    """A one-epoch run of two: (data folder, run folder) to resume."""
    from proxemo_sim.proxemo.train import train

    root = tmp_path_factory.mktemp("resume")
    gaits = list(walk_gaits()) + [Gait(f"{g.key}_again", g.joints, g.label) for g in walk_gaits()]
    write_emotion_gait(root / "data", gaits)
    train(_train_cfg(root / "data", root / "run", epochs=1), progress=False)
    return root / "data", root / "run"


@SLOW_FUZZ
@given(st.data())
def test_train_resume_checkpoint(interrupted_run, data):
    from safetensors.torch import load_file, save_file

    from proxemo_sim.proxemo.train import train

    data_dir, run = interrupted_run
    with fresh_dir() as folder:
        out = folder / "run"
        shutil.copytree(run, out)
        kind = data.draw(st.sampled_from(["state", "state bytes", "tensors", "tensor bytes"]))
        if kind == "state":
            state = json.loads((out / "checkpoint.json").read_text())
            # Mutate the counters and history, not the settings (those give the "settings differ" error).
            counters = {k: v for k, v in state.items() if k != "config"}
            (out / "checkpoint.json").write_text(json.dumps({**data.draw(mutated(counters, JSON_VALUES)),
                                                             "config": state["config"]}))
        elif kind == "state bytes":
            (out / "checkpoint.json").write_bytes(data.draw(st.binary(max_size=200)))
        elif kind == "tensors":
            tensors = load_file(str(out / "checkpoint.safetensors"))
            key = data.draw(st.sampled_from(sorted(tensors)))
            action = data.draw(st.sampled_from(["drop", "reshape", "rename", "nan", "add"]))
            if action == "drop":
                del tensors[key]
            elif action == "reshape":
                tensors[key] = torch.zeros(data.draw(st.lists(st.integers(0, 4), max_size=3)))
            elif action == "rename":
                tensors[data.draw(st.sampled_from(["optim.x.step", "optim.999.step", "optim.0", "optim.0.foo"]))] = \
                    tensors.pop(key)
            elif action == "nan":
                tensors[key] = torch.full_like(tensors[key], float("nan"))
            else:
                tensors["optim.0.extra"] = torch.zeros(1)
            save_file(tensors, str(out / "checkpoint.safetensors"))
        else:
            raw = (out / "checkpoint.safetensors").read_bytes()
            (out / "checkpoint.safetensors").write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1))])
        before = listing(out)
        result = read_or_error(lambda: train(_train_cfg(data_dir, out, epochs=2), resume=True, progress=False), out)
        if result is None:
            assert listing(out) == before  # a refused resume writes nothing
        else:  # counters may have been edited to other valid values: the run still ends cleanly
            assert result["stopped"] == "done" and result["epochs_done"] >= 2


def test_gaits_from_bvh_mapping_file(tmp_path):
    from proxemo_sim.cli import main

    (tmp_path / "w.bvh").write_text(base_bvh())
    for text in (b"[1, 2]", b'{"root": 5}', b'{"root": ["Hips", 3]}', b"\xff", b"[" * 100000, b'{"root": "Nope"}'):
        (tmp_path / "map.json").write_bytes(text)
        code = main(["gaits", "from-bvh", str(tmp_path / "w.bvh"), "--emotion", "happy", "--out",
                     str(tmp_path / "out"), "--mapping", str(tmp_path / "map.json")])
        assert code == 2 and not (tmp_path / "out").exists(), text


def test_the_unmodified_files_load(agent_dir, interrupted_run, tmp_path):
    """The fuzzed readers accept the files the mutations start from (so their success checks are live)."""
    from proxemo_sim.proxemo.train import train

    assert check_scenario_file(scenario_dir() / "doorway.toml").name == "Doorway"
    (tmp_path / "w.bvh").write_text(base_bvh())
    assert len(check_bvh_file(tmp_path / "w.bvh").joints) == 8
    np.save(tmp_path / "w.npy", walk_gaits()[1].joints)
    assert len(check_walk(tmp_path / "w.npy").joints) >= 75
    features, labels = base_h5()
    (tmp_path / "features.h5").write_bytes(features)
    (tmp_path / "labels.h5").write_bytes(labels)
    assert len(check_emotion_gait(tmp_path / "features.h5", tmp_path / "labels.h5")) == 2
    assert check_model_folder(_model_copy(tmp_path)).kind == "fast"
    assert check_agent_folder(_agent_copy(agent_dir, tmp_path)).algo == "ppo"
    data_dir, run = interrupted_run
    shutil.copytree(run, tmp_path / "run")
    assert train(_train_cfg(data_dir, tmp_path / "run", epochs=2), resume=True, progress=False)["epochs_done"] == 2
