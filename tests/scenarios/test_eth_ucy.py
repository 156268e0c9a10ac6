"""ETH-UCY reader, resampling, episodes and manifest (crowdzoo.scenarios.eth_ucy, crowdzoo.scenarios.data_dir)."""

from __future__ import annotations

import copy
import os
import pathlib

import numpy as np
import pytest

from crowdzoo.config import DEFAULT
from crowdzoo.scenarios import eth_ucy as E
from crowdzoo.scenarios.data_dir import DatasetNotFoundError, find_eth_ucy_dir
from crowdzoo.core.episode import straight_line_time_limit

REPO = pathlib.Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------------------------------------ fixtures


def _data_dir() -> pathlib.Path | None:
    for cand in (os.environ.get("CROWDZOO_DATA"), REPO.parent / "shared" / "data" / "eth_ucy"):
        if cand and (pathlib.Path(cand) / "raw" / "all_data").is_dir():
            return pathlib.Path(cand)
    return None


@pytest.fixture(scope="session")
def cache_root(tmp_path_factory):
    """A private cache folder for the whole session, so tests neither read nor fill ~/.cache."""
    root = tmp_path_factory.mktemp("crowdzoo_cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(E.CACHE_ENV_VAR, str(root))
        E.clear_memory_cache()
        yield root
    E.clear_memory_cache()


@pytest.fixture(scope="session")
def data_dir(cache_root) -> pathlib.Path:
    """The ETH-UCY folder: $CROWDZOO_DATA or <repo>/../shared/data/eth_ucy; skip (fail in CI) when absent."""
    found = _data_dir()
    if found is None:
        reason = ("ETH-UCY data not found: set CROWDZOO_DATA to the folder holding raw/all_data/ "
                  "(the Social-GAN datasets.zip layout) or place it at <repo>/../shared/data/eth_ucy")
        if os.environ.get("CROWDZOO_REQUIRE_DATA") == "1":
            pytest.fail(reason)
        pytest.skip(reason)
    return found


@pytest.fixture(scope="session")
def test_set(data_dir):
    return E.episodes("test", data_dir)


@pytest.fixture(scope="session")
def train_set(data_dir):
    return E.episodes("train", data_dir)


def _write(path: pathlib.Path, text: str) -> pathlib.Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


# ------------------------------------------------------------------------------------------------ reader errors


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        ("0\t1\t1.0\t2.0\n10\t1\tabc\t2.0\n", 2, "not a number"),
        ("0\t1\t1.0\t2.0\n10\t1\t1.0\n", 2, "expected 4 columns"),
        ("0\t1\t1.0\t2.0\n0\t2\t1.0\t2.0\t3.0\t4.0\n", 2, "expected 4 columns"),
        ("0\t1\t1.0\t2.0\n\n10\t1\t1.0\t2.0\n", 2, "expected 4 columns"),
        ("0\t1\t1.0\t2.0\n10\t1\t1.5\t2.0\n0\t1\t3.0\t2.0\n", 3, "duplicated row"),
        ("0\t1.5\t1.0\t2.0\n", 1, "whole number"),
        ("0\t1\tnan\t2.0\n", 1, "not finite"),
        ("", 1, "empty file"),
    ],
)
def test_reader_rejects_bad_rows_naming_file_and_line(tmp_path, text, line, fragment):
    f = _write(tmp_path / "bad.txt", text)
    with pytest.raises(ValueError, match=fragment) as info:
        E.read_tracks(f)
    assert f"{f}, line {line}:" in str(info.value)


def test_reader_obsmat_columns_and_wrong_count(tmp_path):
    row = "  7.80e+02  1.0e+00  8.5e+00  0.0e+00  3.5e+00  1.6e+00  0.0e+00  1.7e-01\r\n"
    f = _write(tmp_path / "obsmat.txt", row + row.replace("7.80e+02", "7.86e+02"))
    t = E.read_tracks(f)
    np.testing.assert_array_equal(t.frame, [780, 786])
    np.testing.assert_array_equal(t.xy, [[8.5, 3.5], [8.5, 3.5]])  # columns 3 and 5, not the zero column 4
    g = _write(tmp_path / "x" / "obsmat.txt", row + "  786  1  8.5  0.0  3.5\n")
    with pytest.raises(ValueError, match=r"line 2: expected 8 columns"):
        E.read_tracks(g)


def test_unknown_scene_lists_valid_ones():
    with pytest.raises(ValueError, match="unknown ETH-UCY scene 'students'") as info:
        E.load_scene("students")
    for sc in E.SCENES:
        assert sc in str(info.value)


# ------------------------------------------------------------------------------------------------ data folder


def test_missing_data_message(tmp_path, monkeypatch):
    missing = tmp_path / "nowhere"
    with pytest.raises(DatasetNotFoundError) as info:
        find_eth_ucy_dir(missing)
    msg = str(info.value)
    assert isinstance(info.value, FileNotFoundError)
    for needle in (str(missing), "datasets.zip", "agrimgupta92/sgan", "download_data.sh",
                   "Trajectron-plus-plus", "raw/all_data", "--data-dir", "CROWDZOO_DATA", ".crowdzoo/data/eth_ucy"):
        assert needle in msg, needle
    # Without an argument: the environment variable, then the default folder under $HOME.
    monkeypatch.setenv("CROWDZOO_DATA", str(tmp_path / "env_dir"))
    with pytest.raises(DatasetNotFoundError, match="env_dir"):
        find_eth_ucy_dir()
    monkeypatch.delenv("CROWDZOO_DATA")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    with pytest.raises(DatasetNotFoundError, match=r"home/\.crowdzoo/data/eth_ucy"):
        find_eth_ucy_dir()
    _write(tmp_path / "home/.crowdzoo/data/eth_ucy/raw/all_data/biwi_hotel.txt", "0\t1\t0\t0\n")
    assert find_eth_ucy_dir() == (tmp_path / "home/.crowdzoo/data/eth_ucy").resolve()


def test_missing_scene_file_names_scene(tmp_path, cache_root):
    _write(tmp_path / "raw/all_data/biwi_hotel.txt", "0\t1\t0\t0\n10\t1\t1\t0\n")
    with pytest.raises(DatasetNotFoundError, match=r"scene 'univ'.*students001\.txt"):
        E.load_scene("univ", tmp_path)


# ------------------------------------------------------------------------------------------------ resampling


def _synthetic_hotel(root: pathlib.Path) -> pathlib.Path:
    """A tiny biwi_hotel.txt: ped 1 frames 0–30 with a turn, ped 2 frames 20–40, ped 3 a single row."""
    rows = [
        (0, 1, 0.0, 0.0), (10, 1, 0.4, 0.0), (20, 1, 0.4, 0.6), (30, 1, 1.0, 0.6),
        (20, 2, 5.0, 5.0), (30, 2, 5.0, 4.6), (40, 2, 5.0, 4.2),
        (40, 3, 9.0, 9.0),
    ]
    rows.sort()
    return _write(root / "raw/all_data/biwi_hotel.txt", "".join(f"{f}\t{p}.0\t{x}\t{y}\n" for f, p, x, y in rows))


def test_resampling_is_linear_within_tracks(tmp_path, cache_root):
    _synthetic_hotel(tmp_path)
    (rec,) = E.load_scene("hotel", tmp_path, use_cache=False)
    dt = DEFAULT.world.dt
    assert rec.skipped_single == 1 and rec.num_humans == 2 and rec.num_rows == 8
    assert rec.num_steps == 17  # frames 0..40 = 1.6 s on a 0.1 s grid
    obs_t = np.array([0.0, 0.4, 0.8, 1.2])
    obs = np.array([[0.0, 0.0], [0.4, 0.0], [0.4, 0.6], [1.0, 0.6]])
    xy, vel = rec.track(0)
    assert rec.start[0] == 0 and xy.shape == (13, 2)
    t = np.arange(13) * dt
    for k in range(13):
        j = min(int(np.searchsorted(obs_t, t[k] + 1e-9, side="right")) - 1, 2)
        lam = (t[k] - obs_t[j]) / 0.4
        np.testing.assert_allclose(xy[k], (1 - lam) * obs[j] + lam * obs[j + 1], atol=1e-12)
    np.testing.assert_allclose(xy[::4], obs, atol=1e-12)  # observation times are grid points
    np.testing.assert_allclose(vel[1], [1.0, 0.0], atol=1e-12)  # inside the first segment: 0.4 m / 0.4 s
    np.testing.assert_allclose(vel[4], [0.5, 0.75], atol=1e-12)  # at the corner: central difference
    np.testing.assert_allclose(vel[0], (xy[1] - xy[0]) / dt, atol=1e-12)  # one-sided at the ends
    np.testing.assert_allclose(vel[-1], (xy[-1] - xy[-2]) / dt, atol=1e-12)
    np.testing.assert_allclose(rec.goal[0], obs[-1])
    path_len = 0.4 + 0.6 + 0.6
    np.testing.assert_allclose(rec.pref_speed[0], path_len / 1.2)


def test_active_mask_enter_and_leave(tmp_path, cache_root):
    _synthetic_hotel(tmp_path)
    (rec,) = E.load_scene("hotel", tmp_path, use_cache=False)
    w = rec.window(6, 8)  # steps 6..13
    act = w["active"]
    assert act.shape == (8, 2)
    # ped 1 is active on steps 0..12, ped 2 on steps 8..16 (frames 20..40).
    np.testing.assert_array_equal(act[:, 0], np.arange(6, 14) <= 12)
    np.testing.assert_array_equal(act[:, 1], np.arange(6, 14) >= 8)
    assert np.all(w["positions"][~act] == 0) and np.all(w["velocities"][~act] == 0)
    np.testing.assert_allclose(w["positions"][2, 1], [5.0, 5.0])  # ped 2 enters at its first observation
    np.testing.assert_allclose(w["goals"][1], [5.0, 4.2])
    np.testing.assert_array_equal(rec.active_counts(), [1] * 8 + [2] * 5 + [1] * 4)
    assert rec.window(14, 3)["active"].shape == (3, 1)  # only ped 2 remains


def test_cache_is_written_then_read(tmp_path, monkeypatch):
    monkeypatch.setenv(E.CACHE_ENV_VAR, str(tmp_path / "cache"))
    src = _synthetic_hotel(tmp_path / "data")
    E.clear_memory_cache()
    (first,) = E.load_scene("hotel", tmp_path / "data")
    assert not first.from_cache and list((tmp_path / "cache" / "eth_ucy").glob("biwi_hotel-*.npz"))
    E.clear_memory_cache()
    (second,) = E.load_scene("hotel", tmp_path / "data")
    assert second.from_cache and second.sha256 == first.sha256
    for name in ("start", "length", "offset", "xy", "vel", "goal", "pref_speed", "ped_ids"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    os.utime(src, ns=(src.stat().st_atime_ns, src.stat().st_mtime_ns + 10**9))  # a changed file is re-read
    E.clear_memory_cache()
    (third,) = E.load_scene("hotel", tmp_path / "data")
    assert not third.from_cache
    E.clear_memory_cache()


# ------------------------------------------------------------------------------------------------ real data


needs_data = pytest.mark.eth_ucy


@needs_data
@pytest.mark.parametrize("scene", E.SCENES)
def test_median_speed_per_scene(data_dir, scene):
    speed = E.median_speed(E.load_scene(scene, data_dir))
    if scene == "univ":
        # UNIV is a dense crowd of slow, often standing students: its raw 0.4 s observations give medians of
        # 0.52 m/s (students001) and 0.72 m/s (students003), so no time base puts it in [0.8, 1.8].
        assert 0.5 <= speed <= 1.8
    else:
        assert 0.8 <= speed <= 1.8


@needs_data
def test_eth_time_base_matches_original_velocities(data_dir, tmp_path):
    obsmat = data_dir / "ewap_original/seq_eth/obsmat.txt"
    if not obsmat.is_file():
        pytest.skip("ewap_original/seq_eth/obsmat.txt not in the data folder")
    recorded = np.loadtxt(obsmat)[:, [5, 7]]  # the annotation's own velocities, m/s
    ref = float(np.median(np.linalg.norm(recorded, axis=1)))
    (rec,) = E.load_scene("eth", data_dir)
    assert rec.name == "seq_eth"
    assert abs(E.median_speed([rec]) - ref) < 0.05 * ref
    # Without the original annotation, biwi_eth.txt is read with its real step of 10/6 × 0.4 s.
    (tmp_path / "raw").mkdir()
    (tmp_path / "raw/all_data").symlink_to(data_dir / "raw/all_data", target_is_directory=True)
    (biwi,) = E.load_scene("eth", tmp_path, use_cache=False)
    assert biwi.name == "biwi_eth"
    assert abs(E.median_speed([biwi]) - ref) < 0.1 * ref
    with pytest.raises(E.ManifestMismatchError, match=r"scene 'eth'.*ewap_original/seq_eth/obsmat\.txt"):
        E.episodes("test", tmp_path)


@needs_data
def test_sizes_and_names(test_set, train_set):
    rules = E.EpisodeRules()
    assert len(test_set) == rules.num_test and len(E.load_manifest()["train"]) == rules.num_train
    assert len(train_set) == 3627  # the manifest's train windows before each recording's val range
    ep = test_set[-1]
    assert ep.name == f"eth_ucy/test/zara2/{len([e for e in test_set.entries if e['scene'] == 'zara2']) - 1:04d}"
    assert ep.dataset == "eth_ucy" and test_set[0].name == "eth_ucy/test/eth/0000"
    assert {e["scene"] for e in test_set.entries} == set(E.SCENES)
    with pytest.raises(IndexError):
        test_set[len(test_set)]


@needs_data
def test_episodes_are_valid_dense_and_cross_the_flow(data_dir, test_set, train_set):
    d_c = DEFAULT.world.collision_distance
    geo = {sc: E.scene_geometry(E.load_scene(sc, data_dir)) for sc in E.SCENES}
    rules = E.EpisodeRules()
    for eps, stride in ((test_set, 1), (train_set, 10)):
        for k in range(0, len(eps), stride):
            ep = eps[k]
            ep.validate(collision_distance=d_c)
            assert ep.num_steps == ep.max_steps + 1
            assert ep.dt == DEFAULT.world.dt
            assert ep.human_active[0].sum() >= rules.min_humans_at_start
            # nobody walks into a robot standing at its start during the first start_clear_time seconds
            k = int(round(rules.start_clear_time / ep.dt)) + 1
            d = np.linalg.norm(ep.human_positions[:k] - ep.robot_start, axis=-1)
            assert not np.any(ep.human_active[:k] & (d < d_c)), ep.name
            g = geo[ep.scene]
            assert g.side(ep.robot_start) * g.side(ep.robot_goal) < 0, ep.name
            assert g.is_walkable(ep.robot_start) and g.is_walkable(ep.robot_goal)
            expected = straight_line_time_limit(ep.robot_start, ep.robot_goal, DEFAULT.robot.v_max,
                                                DEFAULT.world.timeout_factor)
            assert abs(ep.time_limit - expected) < 1e-3
            direction = ep.robot_goal - ep.robot_start
            assert abs(np.arctan2(direction[1], direction[0]) - ep.robot_heading) < 1e-12
            # each active run is contiguous
            act = ep.human_active
            runs = (np.diff(act.astype(int), axis=0) == 1).sum(axis=0) + act[0]
            assert np.all(runs == 1)


@needs_data
def test_episode_tracks_match_the_recording(data_dir, test_set):
    recs = {r.name: r for sc in E.SCENES for r in E.load_scene(sc, data_dir)}
    for k in (0, 137, 333, 499):
        e, ep = test_set.entries[k], test_set[k]
        rec = recs[e["recording"]]
        assert ep.start_frame == e["start_frame"] == round(rec.step_to_frame(e["start_step"]))
        w = rec.window(e["start_step"], ep.num_steps, bounds=E.split_bounds(rec, "test"))
        np.testing.assert_array_equal(ep.human_positions, w["positions"])
        np.testing.assert_array_equal(ep.human_goals, w["goals"])
        np.testing.assert_array_equal(ep.human_pref_speed, w["pref_speed"])
        # a track that starts inside the test range has as its goal the last recorded row of the source file, also
        # where the track ends beyond the window
        inside = [(j, i) for j, i in enumerate(w["index"]) if rec.start[i] >= E.split_bounds(rec, "test")[0]]
        np.testing.assert_array_equal(ep.human_goals[[j for j, _ in inside]], rec.goal[[i for _, i in inside]])
        table = E.read_tracks(data_dir / rec.source)
        for j, i in inside[:5]:
            rows = np.flatnonzero(table.ped == rec.ped_ids[i])
            np.testing.assert_array_equal(ep.human_goals[j], table.xy[rows[np.argmax(table.frame[rows])]])


@needs_data
def test_train_and_test_are_disjoint(test_set, train_set):
    def windows(eps):
        return [(e["recording"], e["start_step"], e["start_step"] + round(e["time_limit"] / DEFAULT.world.dt))
                for e in eps.entries]

    train, test = windows(train_set), windows(test_set)
    for rec in {w[0] for w in test}:
        train_end = max(w[2] for w in train if w[0] == rec)
        test_start = min(w[1] for w in test if w[0] == rec)
        assert train_end < test_start, rec
    tasks = lambda eps: {(tuple(e["start"]), tuple(e["goal"])) for e in eps.entries}  # noqa: E731
    assert not tasks(train_set) & tasks(test_set)
    frames = lambda eps: {(e["recording"], e["start_frame"]) for e in eps.entries}  # noqa: E731
    assert not frames(train_set) & frames(test_set)


@needs_data
def test_shipped_manifest_is_rebuilt_identically(data_dir):
    shipped = E.load_manifest()
    rebuilt = E.build_manifest(data_dir, seed=shipped["seed"])
    assert rebuilt == shipped
    small = E.EpisodeRules(num_train=20, num_test=10)
    a = E.build_manifest(data_dir, seed=7, rules=small)
    b = E.build_manifest(data_dir, seed=7, rules=small)
    c = E.build_manifest(data_dir, seed=8, rules=small)
    assert a == b and a["train"] != c["train"]
    for src, info in shipped["sources"].items():
        assert (data_dir / src).stat().st_size == info["size"]


@needs_data
def test_manifest_mismatch_names_the_scene(data_dir):
    shipped = E.load_manifest()

    bad = copy.deepcopy(shipped)
    src = next(k for k, v in bad["sources"].items() if v["scene"] == "zara1")
    bad["sources"][src]["sha256"] = "0" * 64
    with pytest.raises(E.ManifestMismatchError, match=r"scene 'zara1'.*sha256"):
        E.episodes("test", data_dir, manifest=bad)

    bad = copy.deepcopy(shipped)
    k = next(i for i, e in enumerate(bad["test"]) if e["scene"] == "hotel")
    bad["test"][k]["start_frame"] = 10**7
    with pytest.raises(E.ManifestMismatchError, match=r"scene 'hotel'.*outside recording biwi_hotel"):
        E.episodes("test", data_dir, manifest=bad)

    bad = copy.deepcopy(shipped)
    bad["sources"] = {s: v for s, v in bad["sources"].items() if v["scene"] != "univ"}
    with pytest.raises(E.ManifestMismatchError, match=r"scene 'univ'"):
        E.episodes("test", data_dir, manifest=bad)

    bad = copy.deepcopy(shipped)
    bad["test"][0]["scene"] = "atlantis"
    with pytest.raises(E.ManifestMismatchError, match="atlantis"):
        E.episodes("test", data_dir, manifest=bad)


@needs_data
def test_stats_table(data_dir):
    s = E.stats("test", data_dir)
    assert set(s) == {*E.SCENES, "all"}
    assert sum(s[sc]["episodes"] for sc in E.SCENES) == s["all"]["episodes"] == E.EpisodeRules().num_test
    for sc in E.SCENES:
        lo, mean, hi = s[sc]["humans"]
        assert E.EpisodeRules().min_humans_at_start <= lo <= mean <= hi
        assert s[sc]["humans_at_start"][0] >= E.EpisodeRules().min_humans_at_start
    assert s["all"]["humans"][0] == min(s[sc]["humans"][0] for sc in E.SCENES)
    text = E.format_stats(s, "test")
    assert "HiCrowd" in text and "7.3" in text and all(sc in text for sc in E.SCENES)


def test_val_is_the_time_disjoint_tail_of_each_train_range(eth_ucy_dir):
    """Train and val share no time step of any recording; val holds at most 100 episodes per scene; a pedestrian's
    online goal and speed come from its track inside the episode's split only."""
    from collections import Counter

    from crowdzoo.scenarios import get_episodes
    from crowdzoo.scenarios.eth_ucy.manifest import VAL_PER_SCENE, split_bounds

    train = get_episodes("eth_ucy", "train", data_dir=str(eth_ucy_dir))
    val = get_episodes("eth_ucy", "val", data_dir=str(eth_ucy_dir))
    test = get_episodes("eth_ucy", "test", data_dir=str(eth_ucy_dir))
    assert len(test) == 500 and 0 < len(val) <= 5 * VAL_PER_SCENE
    assert max(Counter(e["scene"] for e in val.entries).values()) <= VAL_PER_SCENE
    last_train, first_val = {}, {}
    for rec, first, last in train.step_ranges():
        last_train[rec] = max(last_train.get(rec, -1), last)
    for rec, first, last in val.step_ranges():
        first_val[rec] = min(first_val.get(rec, 10**9), first)
    assert all(last_train[r] < first_val[r] for r in first_val)
    for split, eps in (("val", val), ("test", test), ("train", train)):
        for i in range(0, len(eps), max(1, len(eps) // 40)):
            e, entry = eps[i], eps.entries[i]
            rec = eps._recordings[entry["recording"]]
            lo, hi = split_bounds(rec, split)
            w = rec.window(entry["start_step"], e.max_steps + 1)
            for j, row in enumerate(w["index"]):
                first, last = int(rec.start[row]), int(rec.start[row] + rec.length[row] - 1)
                if first >= lo and last <= hi:  # wholly inside: the recorded goal and speed
                    assert np.array_equal(e.human_goals[j], rec.goal[row]) and e.human_pref_speed[j] == rec.pref_speed[row]
                else:  # the last position inside the split's range
                    k = min(last, hi) - first
                    assert np.array_equal(e.human_goals[j], rec.xy[rec.offset[row] + k])
