"""Recorded datasets: shapes and label consistency, exact round trips, atomic writes, rejection."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from rcnav import fileio
from rcnav.errors import ConfigError, FileFormatError
from rcnav.fileio import save_bundle
from rcnav.teacher.recording import (
    DATASET_KIND,
    DATASET_VERSION,
    Dataset,
    load_dataset,
    record,
    save_dataset,
)

N_ROBOTS, N_STEPS = 8, 4000


# --------------------------------------------------------------------------- helpers


def door_pairs(world) -> set[frozenset[int]]:
    return {frozenset(d.rooms) for d in world.doors}


def my_locate(world, xy: np.ndarray) -> np.ndarray:
    """Room id of points (N, 2) by matplotlib's point-in-polygon (0 = none, -1 = several)."""
    out = np.zeros(len(xy), dtype=np.int64)
    for room in world.rooms:
        inside = MplPath(room.polygon).contains_points(xy)
        out = np.where(inside & (out == 0), room.id, np.where(inside, -1, out))
    return out


def boundary_distance(world, xy: np.ndarray) -> np.ndarray:
    """Distance of points (N, 2) to the nearest room-polygon edge."""
    edges = np.concatenate([np.hstack([r.polygon, np.roll(r.polygon, -1, 0)]) for r in world.rooms])
    a, b = edges[None, :, :2], edges[None, :, 2:]
    p = xy[:, None, :]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / (ab**2).sum(-1), 0, 1)
    return np.linalg.norm(a + t[..., None] * ab - p, axis=-1).min(1)


def bundle_files(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


def rewrite_sidecar(npz: Path, **changes) -> None:
    side = npz.with_suffix(".json")
    meta = json.loads(side.read_text())
    meta.update(changes)
    side.write_text(json.dumps(meta))


def fix_hash(npz: Path) -> None:
    """Make the sidecar's npz_sha256 agree with the (damaged) npz, to reach the npz reader."""
    rewrite_sidecar(npz, npz_sha256=fileio.file_sha256(npz))


@pytest.fixture(scope="module")
def data_e2(e2) -> Dataset:
    return record(e2, N_ROBOTS * N_STEPS, n_robots=N_ROBOTS, seed=11)


@pytest.fixture(scope="module")
def data_e1(e1) -> Dataset:
    return record(e1, N_ROBOTS * N_STEPS, n_robots=N_ROBOTS, seed=12)


@pytest.fixture(scope="module")
def small(e1) -> Dataset:
    return record(e1, 403, n_robots=4, seed=1)


@pytest.fixture()
def saved(tmp_path, small) -> Path:
    return save_dataset(tmp_path / "d.npz", small)


# --------------------------------------------------------------------------- record


@pytest.mark.parametrize(
    ("n", "robots", "B", "T"), [(1001, 4, 4, 251), (400, 4, 4, 100), (3, 8, 3, 1)]
)
def test_record_shapes(e1, n, robots, B, T):
    d = record(e1, n, n_robots=robots, seed=0)
    assert (d.n_sequences, d.n_steps) == (B, T)
    assert d.n_samples >= n and d.n_samples - n < B
    shapes = {
        "sensors": (B, T, 8),
        "goal": (B, T),
        "room": (B, T),
        "prev_room": (B, T),
        "command": (B, T, 2),
        "executed": (B, T, 2),
        "perturbed": (B, T),
        "pose": (B, T, 3),
        "segment": (B, T),
    }
    for k, shape in shapes.items():
        assert getattr(d, k).shape == shape, k
    assert d.perturbed.dtype == bool and d.room.dtype == np.int64
    assert d.meta["n_steps"] == T and d.meta["n_robots"] == B and d.meta["requested_samples"] == n
    d.validate()


@pytest.mark.parametrize("which", ["data_e1", "data_e2"])
def test_room_labels(which, request):
    d = request.getfixturevalue(which)
    world = request.getfixturevalue(which[-2:])
    pairs = door_pairs(world)
    assert np.isin(d.room, world.room_ids).all()
    for b in range(d.n_sequences):
        room, prev = d.room[b], d.prev_room[b]
        # prev_room recomputed from the room sequence alone
        want = np.zeros_like(prev)
        last = 0
        for t in range(1, len(room)):
            if room[t] != room[t - 1]:
                last = room[t - 1]
                assert frozenset((room[t - 1], room[t])) in pairs, (b, t, room[t - 1], room[t])
            want[t] = last
        assert np.array_equal(prev, want), b
        changed = np.flatnonzero(np.diff(room) != 0)
        if changed.size:
            assert np.all(prev[: changed[0] + 1] == 0) and np.all(prev[changed[0] + 1 :] != 0)
        assert not np.any((prev != 0) & (prev == room))
    assert (d.prev_room != 0).mean() > 0.3  # the drives are long enough to change rooms
    # room labels agree with an independent point-in-polygon test, except on room boundaries
    xy = d.pose[..., :2].reshape(-1, 2)
    mine = my_locate(world, xy)
    bad = mine != d.room.ravel()
    assert bad.mean() < 1e-3, bad.mean()
    if bad.any():
        assert boundary_distance(world, xy[bad]).max() < 1.0


@pytest.mark.parametrize("which", ["data_e1", "data_e2"])
def test_goal_segment_sensor_labels(which, request):
    d = request.getfixturevalue(which)
    world = request.getfixturevalue(which[-2:])
    assert np.isin(d.goal, world.goal_rooms).all()
    seg_step = np.diff(d.segment, axis=1)
    assert set(np.unique(seg_step)) <= {0, 1}
    goal_changed = np.diff(d.goal, axis=1) != 0
    assert not np.any(goal_changed & (seg_step == 0)), "the goal changed inside a segment"
    # a new segment's goal is another goal room than the one the robot is in
    b, t = np.nonzero(seg_step)
    assert b.size > 0
    assert np.all(d.goal[b, t + 1] != d.room[b, t + 1])
    assert np.all(d.goal[:, 0] != d.room[:, 0])
    assert np.all(np.isfinite(d.sensors)) and d.sensors.min() >= 0 and d.sensors.max() <= 1
    assert d.sensors.max() > 0.2  # walls are seen (the supervisor keeps ~10 cm off them)
    assert np.abs(d.command).max() <= 300 and np.abs(d.executed).max() <= 300


@pytest.mark.parametrize("which", ["data_e1", "data_e2"])
def test_perturbation_labels(which, request):
    d = request.getfixturevalue(which)
    differs = np.any(d.executed != d.command, axis=-1)
    assert not np.any(differs & ~d.perturbed)
    same = d.perturbed & ~differs
    assert np.all(np.abs(d.command[same]) == 300)  # only where clipping ate the offset
    assert 0.05 <= d.perturbed.mean() <= 0.16, d.perturbed.mean()
    assert d.meta["perturb"] is True
    assert d.meta["collisions"] <= 3 and d.meta["collisions"] == sum(d.meta["collisions_per_robot"])


@pytest.mark.parametrize("which", ["data_e1", "data_e2"])
def test_pose_follows_executed_commands(which, request):
    """Heading change per step is exactly the executed wheel difference (contacts move x, y)."""
    d = request.getfixturevalue(which)
    r = d.meta["robot"]
    cm_per_step = 2 * math.pi * r["wheel_radius"] / r["steps_per_rev"]
    w = (d.executed[:, :-1, 1] - d.executed[:, :-1, 0]) * cm_per_step / r["axle"] * r["dt"]
    dth = np.diff(d.pose[..., 2], axis=1)
    err = (dth - w + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(err).max() < 1e-9
    # and speed: no step moves further than the top speed allows
    step = np.hypot(*np.diff(d.pose[..., :2], axis=1).transpose(2, 0, 1))
    assert step.max() <= r["max_speed"] * cm_per_step * r["dt"] + 1e-9


def test_record_without_perturbation(e1):
    d = record(e1, 2000, n_robots=4, seed=2, perturb=False)
    assert not d.perturbed.any() and np.array_equal(d.command, d.executed)
    assert d.meta["perturb"] is False


def test_record_deterministic(e1):
    a = record(e1, 1200, n_robots=4, seed=9)
    b = record(e1, 1200, n_robots=4, seed=9)
    c = record(e1, 1200, n_robots=4, seed=10)
    for k in a.arrays():
        assert np.array_equal(a.arrays()[k], b.arrays()[k]), k
    assert a.meta == b.meta
    assert not np.array_equal(a.pose, c.pose)


def test_driver_hands_robots_back_with_nan_and_masks_its_own_steps(e1):
    """Robot 0 is always handed back: it drives exactly as the supervisor alone would."""
    alone = record(e1, 3000, n_robots=3, seed=4, perturb=False)
    turn = np.array([-80.0, 900.0])  # beyond the wheel limit: clipped

    def driver(readings, goal, state):
        out = np.tile(turn, (3, 1))
        out[0] = np.nan
        return out

    d = record(e1, 3000, n_robots=3, seed=4, perturb=False, driver=driver, mask_driver=True)
    for k in ("sensors", "pose", "command", "executed", "room"):
        np.testing.assert_array_equal(getattr(d, k)[0], getattr(alone, k)[0], err_msg=k)
    assert not d.perturbed[0].any() and d.perturbed[1:].all()
    lim = d.meta["robot"]["max_speed"]
    np.testing.assert_array_equal(d.executed[1:], np.broadcast_to([-80.0, lim], (2, 1000, 2)))
    assert not np.array_equal(d.command[1], d.executed[1])  # the labels stay the supervisor's
    assert d.meta["mask_driver"] is True
    unmasked = record(e1, 3000, n_robots=3, seed=4, perturb=False, driver=driver)
    assert not unmasked.perturbed.any()  # DAgger: the driver's steps are targets


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_samples": 0}, "samples"),
        ({"n_samples": -5}, "samples"),
        ({"n_samples": 2.5}, "samples"),
        ({"n_robots": 0}, "robots"),
        ({"n_robots": -1}, "robots"),
    ],
)
def test_record_rejects_nonsense(e1, kwargs, field):
    args = {"n_samples": 100, "n_robots": 2, **kwargs}
    with pytest.raises(ConfigError, match=field):
        record(e1, args.pop("n_samples"), **args)


# --------------------------------------------------------------------------- round trip, atomic


def test_round_trip_exact(tmp_path, small, e1):
    path = save_dataset(tmp_path / "d.npz", small)
    assert path == tmp_path / "d.npz"
    assert bundle_files(tmp_path) == ["d.json", "d.npz"]  # no temp files left
    back = load_dataset(path, world=e1)
    for k, a in small.arrays().items():
        b = getattr(back, k)
        assert b.dtype == a.dtype and np.array_equal(a, b), k
    # metadata survive as JSON (tuples come back as lists), plus the bundle header
    assert {k: back.meta[k] for k in small.meta} == json.loads(json.dumps(small.meta))
    assert back.meta["kind"] == DATASET_KIND and back.meta["format_version"] == DATASET_VERSION


def test_suffix_added(tmp_path, small):
    path = save_dataset(tmp_path / "d", small)
    assert path.name == "d.npz" and bundle_files(tmp_path) == ["d.json", "d.npz"]
    load_dataset(path)
    # loading by the name given to save finds the same files
    np.testing.assert_array_equal(load_dataset(tmp_path / "d").sensors, small.sensors)


def test_failed_write_leaves_nothing(tmp_path, small, monkeypatch):
    def boom(*args, **kwargs):
        Path(args[0]).write_bytes(b"PK\x03\x04 half")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(OSError, match="disk full"):
        save_dataset(tmp_path / "d.npz", small)
    assert bundle_files(tmp_path) == []


def test_failed_overwrite_keeps_old_pair(tmp_path, small, monkeypatch):
    path = save_dataset(tmp_path / "d.npz", small)
    before = path.read_bytes(), path.with_suffix(".json").read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(OSError):
        save_dataset(path, small)
    assert bundle_files(tmp_path) == ["d.json", "d.npz"]
    assert (path.read_bytes(), path.with_suffix(".json").read_bytes()) == before
    load_dataset(path)


def _fail_sidecar_write(monkeypatch):
    real = Path.write_text

    def half(self, text, *args, **kwargs):
        real(self, text[: len(text) // 2])
        raise OSError("disk full")

    monkeypatch.setattr(Path, "write_text", half)


def test_failed_sidecar_write_leaves_nothing_loadable(tmp_path, small, monkeypatch):
    _fail_sidecar_write(monkeypatch)
    with pytest.raises(OSError):
        save_dataset(tmp_path / "d.npz", small)
    monkeypatch.undo()
    names = bundle_files(tmp_path)
    assert "d.npz" not in names and "d.json" not in names, names


def test_failed_sidecar_write_leaves_no_temp_files(tmp_path, small, monkeypatch):
    _fail_sidecar_write(monkeypatch)
    with pytest.raises(OSError):
        save_dataset(tmp_path / "d.npz", small)
    monkeypatch.undo()
    assert bundle_files(tmp_path) == []


def test_resave_loaded_subset(tmp_path, saved):
    back = load_dataset(saved)
    sub = Dataset(**{k: v[:2] for k, v in back.arrays().items()}, meta=back.meta)
    path = save_dataset(tmp_path / "sub.npz", sub)
    again = load_dataset(path)
    assert np.array_equal(again.pose, back.pose[:2])


# --------------------------------------------------------------------------- rejection


def expect_error(path: Path, *fields: str, world=None):
    """load_dataset must raise FileFormatError naming the file (by name) and each field."""
    pattern = "".join(f"(?=.*{re.escape(f)})" for f in fields)
    with pytest.raises(FileFormatError, match=re.compile(pattern, re.S)):
        load_dataset(path, world=world)


def test_truncated_npz(saved):
    saved.write_bytes(saved.read_bytes()[:-100])
    expect_error(saved, "d.npz", "npz_sha256")


def test_flipped_byte_npz(saved):
    raw = bytearray(saved.read_bytes())
    raw[len(raw) // 2] ^= 0x5A
    saved.write_bytes(bytes(raw))
    expect_error(saved, "d.npz", "npz_sha256")


def test_truncated_npz_with_matching_hash(saved):
    saved.write_bytes(saved.read_bytes()[: len(saved.read_bytes()) // 2])
    fix_hash(saved)
    expect_error(saved, "d.npz", "npz")


def test_damaged_deflate_with_matching_hash(saved, tmp_path):
    raw = saved.read_bytes()
    side = saved.with_suffix(".json").read_text()
    target = tmp_path / "c.npz"
    for off in range(200, len(raw) - 200, 97):
        b = bytearray(raw)
        b[off] ^= 0xFF
        target.write_bytes(bytes(b))
        target.with_suffix(".json").write_text(side)
        fix_hash(target)
        # With the hash made to match, a flip in bytes zip does not check can go unnoticed; what
        # must never happen is another exception type escaping (zlib.error, KeyError, ...).
        try:
            load_dataset(target)
        except FileFormatError as e:
            assert "c.npz" in str(e)


def test_missing_npz(tmp_path):
    expect_error(tmp_path / "nothing.npz", "nothing.npz", "not found")


def test_missing_sidecar(saved):
    saved.with_suffix(".json").unlink()
    expect_error(saved, "d.json", "sidecar")


def test_bad_json(saved):
    saved.with_suffix(".json").write_text('{"kind": "rcnav-dataset", ')
    expect_error(saved, "d.json", "JSON")


def test_json_not_an_object(saved):
    saved.with_suffix(".json").write_text("[1, 2]")
    expect_error(saved, "d.json", "object")


def test_wrong_format_version(saved):
    rewrite_sidecar(saved, format_version=DATASET_VERSION + 1)
    expect_error(saved, "d.json", "format_version")


def test_wrong_kind(saved):
    rewrite_sidecar(saved, kind="rcnav-model")
    expect_error(saved, "d.json", "kind")


def _arrays(d: Dataset) -> dict[str, np.ndarray]:
    return {k: v.copy() for k, v in d.arrays().items()}


@pytest.mark.parametrize(
    ("name", "change"),
    [
        ("room", lambda a: a[:, :-1]),
        ("sensors", lambda a: a[..., None]),
        ("sensors", lambda a: a[0]),
        ("command", lambda a: a[..., :1]),
        ("pose", lambda a: a[None]),
        ("perturbed", lambda a: a.astype(np.int64)),
        ("goal", lambda a: a.astype(np.float32)),
    ],
)
def test_wrong_shape_or_dtype(tmp_path, small, name, change):
    arrays = _arrays(small)
    arrays[name] = change(arrays[name])
    save_bundle(tmp_path / "w.npz", DATASET_KIND, DATASET_VERSION, arrays, small.meta)
    expect_error(tmp_path / "w.npz", "w.npz", name)


def test_sensor_count_disagrees_with_meta(tmp_path, small):
    arrays = _arrays(small)
    arrays["sensors"] = np.ascontiguousarray(arrays["sensors"][..., :7])
    save_bundle(tmp_path / "w.npz", DATASET_KIND, DATASET_VERSION, arrays, small.meta)
    expect_error(tmp_path / "w.npz", "w.npz", "sensors")


def test_sensors_out_of_range(tmp_path, small):
    arrays = _arrays(small)
    arrays["sensors"][0, 0, 0] = 1.5
    save_bundle(tmp_path / "w.npz", DATASET_KIND, DATASET_VERSION, arrays, small.meta)
    expect_error(tmp_path / "w.npz", "w.npz", "sensors")


def test_missing_array(tmp_path, small):
    arrays = _arrays(small)
    del arrays["segment"]
    save_bundle(tmp_path / "w.npz", DATASET_KIND, DATASET_VERSION, arrays, small.meta)
    expect_error(tmp_path / "w.npz", "w.npz", "segment")


def test_empty_arrays(tmp_path, small):
    arrays = {k: v[:, :0] for k, v in _arrays(small).items()}
    save_bundle(tmp_path / "w.npz", DATASET_KIND, DATASET_VERSION, arrays, small.meta)
    try:
        load_dataset(tmp_path / "w.npz")
    except FileFormatError:
        pass  # rejecting an empty dataset is fine; crashing with another error is not


def test_wrong_world(saved, e1, e2):
    load_dataset(saved, world=e1)
    expect_error(saved, "d.npz", "world.sha256", world=e2)


def test_world_field_missing(tmp_path, small, e1):
    meta = {k: v for k, v in small.meta.items() if k != "world"}
    save_bundle(tmp_path / "w.npz", DATASET_KIND, DATASET_VERSION, small.arrays(), meta)
    load_dataset(tmp_path / "w.npz")  # fine without a world to check against
    expect_error(tmp_path / "w.npz", "w.npz", "world.sha256", world=e1)


# ------------------------------------------------------------------ edited sidecars, bad values


def test_hand_edited_sidecar_is_refused(saved):
    """The sidecar's body has a hash of its own: an edit (here the wheel speed the navigation
    targets are scaled by) is refused, not trusted."""
    side = saved.with_suffix(".json")
    meta = json.loads(side.read_text())
    meta["robot"]["max_speed"] = 150.0
    side.write_text(json.dumps(meta))
    expect_error(saved, "d.json", "meta_sha256", "edited")


def test_sidecar_hash_is_of_the_body_as_canonical_json(saved):
    """An independent computation of the body's hash gives the one the file holds."""
    from independent import write_signed_sidecar

    side = saved.with_suffix(".json")
    stored = json.loads(side.read_text())["meta_sha256"]
    copy = saved.with_name("copy.json")
    write_signed_sidecar(copy, json.loads(side.read_text()))
    assert json.loads(copy.read_text())["meta_sha256"] == stored
    assert len(stored) == 64


def _bad(small: Dataset, **changes) -> Dataset:
    arrays = {**small.arrays(), **{k: v for k, v in changes.items() if k != "meta"}}
    return Dataset(**arrays, meta=changes.get("meta", small.meta))


@pytest.mark.parametrize(
    "field, change",
    [
        ("command", lambda d: {"command": np.where(d.command > 0, np.nan, d.command)}),
        ("pose", lambda d: {"pose": np.full_like(d.pose, np.inf)}),
        ("robot.max_speed", lambda d: {"meta": {**d.meta, "robot": {"max_speed": 0.0}}}),
        ("robot.max_speed", lambda d: {"meta": {**d.meta, "robot": {"max_speed": "fast"}}}),
        ("'robot'", lambda d: {"meta": {**d.meta, "robot": []}}),
        ("sensors.angles_deg", lambda d: {"meta": {**d.meta, "sensors": {"angles_deg": 5}}}),
    ],
)
def test_values_and_metadata_are_checked(small, field, change):
    small.validate()
    with pytest.raises(FileFormatError, match=re.escape(field)):
        _bad(small, **change(small)).validate("here.npz")


def test_rooms_must_be_the_worlds(small, e1):
    small.check_world(e1)
    for field, change in (
        ("room", {"room": np.where(small.room == 1, 99, small.room)}),
        ("prev_room", {"prev_room": np.full_like(small.prev_room, -1)}),
        ("goal", {"goal": np.full_like(small.goal, 4)}),  # the corridor is no goal room
    ):
        with pytest.raises(FileFormatError, match=rf"here.npz: {field}: \[(99|-1|4)\] not among"):
            _bad(small, **change).check_world(e1, "here.npz")


def test_sidecar_from_before_the_body_hash_still_loads(saved, small):
    """Files written before sidecars hashed their own body (format version 1) have no
    'meta_sha256': they load as they did (nothing to check them against)."""
    side = saved.with_suffix(".json")
    meta = json.loads(side.read_text())
    del meta["meta_sha256"]
    meta["format_version"] = 1
    side.write_text(json.dumps(meta))
    back = load_dataset(saved)
    np.testing.assert_array_equal(back.sensors, small.sensors)


def test_version_1_sidecar_with_its_hash_is_still_checked(saved):
    side = saved.with_suffix(".json")
    meta = json.loads(side.read_text())
    meta["format_version"] = 1
    meta["seed"] = meta.get("seed", 0) + 1
    side.write_text(json.dumps(meta))
    expect_error(saved, "d.json", "meta_sha256", "edited")


@pytest.mark.parametrize("edit", ["seed", "robot.max_speed", "none"])
def test_current_sidecar_without_its_hash_is_refused(saved, edit):
    """Deleting 'meta_sha256' does not get an edited sidecar of the current version past."""
    side = saved.with_suffix(".json")
    meta = json.loads(side.read_text())
    del meta["meta_sha256"]
    if edit == "seed":
        meta["seed"] = meta.get("seed", 0) + 1
    elif edit == "robot.max_speed":
        meta["robot"]["max_speed"] = 150.0
    side.write_text(json.dumps(meta))
    assert meta["format_version"] == DATASET_VERSION
    expect_error(saved, "d.json", "meta_sha256", "missing")


def _resaved(tmp_path: Path, small: Dataset, **arrays) -> Path:
    """`small` with some arrays replaced, saved with matching hashes (a crafted file)."""
    path = tmp_path / "x.npz"
    save_bundle(path, DATASET_KIND, DATASET_VERSION, {**_arrays(small), **arrays}, small.meta)
    return path


@pytest.mark.parametrize("name", ["sensors", "command", "executed", "pose"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_arrays_are_refused_naming_file_and_array(tmp_path, small, name, bad):
    a = _arrays(small)[name]
    a[1, 2, 0] = bad
    path = _resaved(tmp_path, small, **{name: a})
    with pytest.raises(FileFormatError, match=rf"x\.npz: array '{name}' has non-finite"):
        load_dataset(path)


@pytest.mark.parametrize("where", [(0, 1e9), (1, -1e-3), (0, -5.0), (1, 1e9)])
def test_poses_outside_the_world_are_refused(tmp_path, small, e1, where):
    axis, value = where
    pose = _arrays(small)["pose"]
    pose[2, 7, axis] = value if value < 0 else e1.size[axis] + value
    path = _resaved(tmp_path, small, pose=pose)
    load_dataset(path)  # no world to check against
    with pytest.raises(FileFormatError, match=r"x\.npz: pose: .*sequence 2, step 7.* outside"):
        load_dataset(path, world=e1)


def test_not_a_zip_file(saved):
    np.save(saved.with_name("plain.npy"), np.zeros(3))
    saved.write_bytes(saved.with_name("plain.npy").read_bytes())
    fix_hash(saved)
    expect_error(saved, "d.npz", "not an npz archive")


def test_missing_file_is_named_as_given(tmp_path):
    with pytest.raises(FileFormatError, match=r"^\S*/runs/x: file not found \(nor x\.npz\)$"):
        load_dataset(tmp_path / "runs" / "x")


@pytest.mark.parametrize("depth", [40, 100_000])
def test_deeply_nested_sidecar(saved, depth):
    side = saved.with_suffix(".json")
    meta = json.loads(side.read_text())
    text = json.dumps(meta)[:-1] + ', "deep": ' + "[" * depth + "]" * depth + "}"
    side.write_text(text)
    expect_error(saved, "d.json", "nested more than")


@pytest.mark.parametrize("value", [[], "fast", 0.0, -1, None])
def test_edited_time_step_is_refused(saved, value):
    """robot.dt scales the time dataset figures show: an edit made to match its hash is refused
    on load (it crashed `dataset show` before)."""
    from independent import write_signed_sidecar

    side = saved.with_suffix(".json")
    meta = json.loads(side.read_text())
    meta["robot"]["dt"] = value
    write_signed_sidecar(side, meta)
    expect_error(saved, "d.npz", "robot.dt")


@pytest.mark.parametrize("digits", [25, 5000])
def test_huge_integers_in_the_sidecar(saved, digits):
    side = saved.with_suffix(".json")
    text = side.read_text().replace('"seed": 1', '"seed": ' + "7" * digits)
    assert text != side.read_text()
    side.write_text(text)
    expect_error(saved, "d.json", "too large")


def test_sidecar_that_is_null(saved):
    saved.with_suffix(".json").write_text("null")
    expect_error(saved, "d.json", "top level must be a JSON object")
