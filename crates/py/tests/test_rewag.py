"""The Python package against the Rust CLI and its own promises.

Run by `.ci/test` after `maturin develop --release`; needs the workspace's
release `rewag` binary (built by the same script) and the shipped model.
"""

import csv
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import rewag

ROOT = Path(__file__).resolve().parents[3]
MODEL = ROOT / "models" / "synthetic-bins16-120m.safetensors"
CLI = Path(os.environ.get("REWAG_BIN", ROOT / "target" / "release" / "rewag"))

# A 1 km city: 289 tiles, built in seconds with the small model.
CITY_SEED, SIZE_KM = 5, 1.0
DRIVE_SEED, FRAMES = 2, 12


@pytest.fixture(scope="module")
def model():
    assert MODEL.is_file(), f"the shipped model is missing: looked for {MODEL}"
    return rewag.Model.load(MODEL)


@pytest.fixture(scope="module")
def city():
    return rewag.City(CITY_SEED, "grid", SIZE_KM)


@pytest.fixture(scope="module")
def db(model, city, tmp_path_factory):
    calls = []
    out = tmp_path_factory.mktemp("db") / "city.rwdb"
    built = rewag.build_db(model, city, out, progress=lambda d, t: calls.append((d, t)))
    assert len(built) == 17 * 17
    assert calls and calls[-1] == (len(built), len(built)), calls
    return built, out


def test_build_db_takes_the_cli_tile_stride(model, tmp_path):
    """tile_stride=30 gives the CLI's overlapping grid (four times the
    tiles of a small city, near enough); a stride above the side is refused."""
    small = rewag.City(11, "grid", 0.3)
    plain = rewag.build_db(model, small, tmp_path / "plain.rwdb")
    half = rewag.build_db(model, small, tmp_path / "half.rwdb", tile_stride=30.0)
    assert len(plain) == 5 * 5
    assert len(half) == 10 * 10
    # The model's own tiles: 120 m images around cells 60 m apart.
    assert (plain.tile_side, plain.tile_stride) == (120.0, 60.0)
    assert (half.tile_side, half.tile_stride) == (120.0, 30.0)
    cli = tmp_path / "cli.rwdb"
    subprocess.run(
        [str(CLI), "build-db", "--model", str(MODEL), "--out", str(cli),
         "--city", "11", "--size-km", "0.3", "--tile-stride", "30"],
        check=True, capture_output=True,
    )
    np.testing.assert_allclose(rewag.Database.open(cli).descriptors, half.descriptors, atol=1e-6)
    with pytest.raises(ValueError, match="tile_stride"):
        rewag.build_db(model, small, tmp_path / "gaps.rwdb", tile_stride=150.0)


def test_localization_equals_the_cli(model, city, db, tmp_path):
    """A drive localized through the Python API gives the CLI's track on the
    same city, drive, prior and seed (track.csv has three decimals)."""
    assert CLI.is_file(), f"the rewag binary is missing: looked for {CLI} (set REWAG_BIN)"
    database, db_path = db
    frames = city.drive(DRIVE_SEED, FRAMES)
    start = frames[0]
    lat, lon = database.latlon(start["east"] + 150.0, start["north"] - 100.0)
    sigma = 300.0

    h, w = model.ground_size
    loc = rewag.Localizer(model, database, prior=(lat, lon, sigma), particles=5000, seed=3)
    ours = []
    for f in frames:
        image = city.render_view(f["east"], f["north"], f["camera_heading"], 90.0, w, h)
        ours.append(loc.step(image, odometry=f["odometry"], heading=f["compass"], t=f["t"]))

    out = tmp_path / "cli"
    subprocess.run(
        [str(CLI), "localize", "--model", str(MODEL), "--db", str(db_path),
         "--city", str(CITY_SEED), "--size-km", str(SIZE_KM),
         "--drive-seed", str(DRIVE_SEED), "--frames", str(FRAMES),
         "--prior", f"{lat!r},{lon!r}", "--sigma", str(sigma),
         "--particles", "5000", "--seed", "3", "--out", str(out), "--clouds", "0"],
        check=True, capture_output=True, text=True,
    )
    with open(out / "track.csv", newline="") as f:
        theirs = list(csv.DictReader(f))
    assert len(theirs) == len(ours) == FRAMES
    for e, row in zip(ours, theirs):
        assert e.frame == int(row["step"])
        for ours_v, key in ((e.east, "east"), (e.north, "north"), (e.spread, "spread")):
            assert abs(ours_v - float(row[key])) <= 1.5e-3, (e, key, row[key])
        assert abs(e.ess - float(row["ess"])) <= 0.051, (e, row["ess"])
    # Not a trivial agreement: the filter moved from its prior.
    assert abs(ours[-1].east - ours[0].east) + abs(ours[-1].north - ours[0].north) > 50.0


@pytest.mark.parametrize(
    "bad, said",
    [
        (np.zeros((32, 64, 3), dtype=np.float32), "dtype float32"),
        (np.zeros((32, 64), dtype=np.uint8), "dtype uint8 and shape [32, 64]"),
        (np.zeros((32, 64, 4), dtype=np.uint8), "shape [32, 64, 4]"),
        (np.zeros((0, 64, 3), dtype=np.uint8), "shape [0, 64, 3]"),
        ([[1, 2, 3]], "a list"),
    ],
)
def test_wrong_images_raise_value_error(model, db, bad, said):
    with pytest.raises(ValueError, match=r"shape \(height, width, 3\)") as e:
        model.ground_descriptor(bad)
    assert said in str(e.value)
    loc = rewag.Localizer(model, db[0], prior="uniform", particles=1000)
    with pytest.raises(ValueError, match=r"uint8 array of shape \(height, width, 3\)"):
        loc.step(bad)


def test_bad_settings_raise(model, db):
    assert rewag.world.City is rewag.City
    database = db[0]
    with pytest.raises(ValueError, match="prior"):
        rewag.Localizer(model, database, prior="everywhere")
    with pytest.raises(ValueError, match="compass"):
        rewag.Localizer(model, database, prior="uniform", compass="north")
    with pytest.raises(ValueError, match="compass noise"):
        rewag.Localizer(model, database, prior="uniform", compass=float("nan"))
    with pytest.raises(ValueError):
        rewag.Localizer(model, database, prior="uniform", particles=0)
    with pytest.raises(OSError, match="no-such.safetensors"):
        rewag.Model.load("no-such.safetensors")
    with pytest.raises(ValueError, match="style"):
        rewag.City(1, "baroque")


def test_descriptors_and_similarity_agree_with_the_database(model, city, db):
    """tile_descriptors of a tile image gives the row the database stores;
    similarity through the shortcut ranks the true tile above a far one."""
    database = db[0]
    frame = city.drive(DRIVE_SEED, 1)[0]
    index, offset = database.locate(frame["east"], frame["north"])
    stored = database.descriptors
    heading = frame["camera_heading"]
    # A model with heading bins describes each tile once per bin, turned so
    # that the bin's heading faces up; a pose is scored in the nearest turn.
    bins, turns = model.heading_bins, database.turns
    assert turns == max(bins, 1)
    turn = round(heading / (360.0 / bins)) % bins if bins else 0
    up = turn * 360.0 / bins if bins else None
    width = model.tile_descriptors([city.render_tile(0.0, 0.0)]).shape[1]
    assert stored.shape == (len(database) * turns, width)
    # The tile's centre, as the database grid places it (offsets are in
    # tile sides, and the shipped model's tiles are wider than their cells).
    dx, dy = offset
    side = database.tile_side
    # A database built with the model's defaults has the model's tiling.
    assert (model.tile_side, model.tile_stride) == (side, database.tile_stride)
    cx, cy = frame["east"] - dx * side, frame["north"] - dy * side
    tile = city.render_tile(cx, cy, side, model.tile_size[1], up_deg=up)
    ours = model.tile_descriptors(np.stack([tile]))[0]
    assert np.allclose(ours, stored[index * turns + turn], atol=1e-5)
    assert abs(np.linalg.norm(ours) - 1.0) < 1e-4

    h, w = model.ground_size
    view = city.render_view(frame["east"], frame["north"], heading, 90.0, w, h)
    sims = np.array([model.similarity(view, stored[i * turns + turn], offset, heading)
                     for i in range(len(database))])
    assert np.all(np.abs(sims) <= 1.0 + 1e-5)
    # The shipped model's true tile is far above the median tile.
    assert (sims < sims[index]).mean() > 0.5, (sims[index], np.median(sims))


def _progress_while(work):
    """How many times a second Python thread ran while `work()` did."""
    ticks, done = [0], threading.Event()

    def count():
        while not done.is_set():
            ticks[0] += 1
            time.sleep(0.0005)

    t = threading.Thread(target=count)
    t.start()
    time.sleep(0.01)
    before = ticks[0]
    try:
        work()
    finally:
        done.set()
        t.join()
    return ticks[0] - before


def test_step_and_build_db_release_the_gil(model, city, db, tmp_path):
    database = db[0]
    h, w = model.ground_size
    loc = rewag.Localizer(model, database, prior="uniform", particles=1_000_000)
    image = city.render_view(300.0, 300.0, 0.0, 90.0, w, h)
    started = time.perf_counter()
    ticks = _progress_while(lambda: loc.step(image, heading=0.0))
    took = time.perf_counter() - started
    # Held, the GIL stops the counter for the whole call (a tick or two at
    # its edges); released, the counter ticks about every 0.5–1 ms.
    assert took > 0.02, f"the step was too quick ({took:.3f} s) to tell"
    assert ticks >= max(5, 0.1 * took / 0.0005), (ticks, took)

    small = rewag.City(9, "grid", 0.6)
    ticks = _progress_while(lambda: rewag.build_db(model, small, tmp_path / "small.rwdb"))
    assert ticks > 20, ticks


def test_particles_and_headings_without_compass(model, city, db):
    database = db[0]
    loc = rewag.Localizer(model, database, prior="uniform", particles=3000, compass="none")
    h, w = model.ground_size
    f = city.drive(DRIVE_SEED, 2)
    e = None
    for k, fr in enumerate(f):
        img = city.render_view(fr["east"], fr["north"], fr["camera_heading"], 90.0, w, h)
        e = loc.step(img, odometry=None if k == 0 else fr["vehicle_odometry"])
    p = loc.particles()
    assert set(p) == {"east", "north", "weight", "heading"}
    assert p["east"].shape == p["weight"].shape == p["heading"].shape == (3000,)
    assert abs(p["weight"].sum() - 1.0) < 1e-6
    assert e.heading is not None and 0.0 <= e.heading_spread <= 180.0
    with pytest.raises(ValueError, match="yaw_deg"):
        loc.step(img, odometry={"forward": 1.0, "left": 0.0})
    # Not told how many, the heading-bins model without a compass gets the
    # CLI's default cloud: twice the paper's 30,000; with one, the paper's.
    assert model.heading_bins > 0
    wide = rewag.Localizer(model, database, prior="uniform", compass="none")
    assert wide.particles()["east"].shape == (60000,)
    plain = rewag.Localizer(model, database, prior="uniform")
    assert plain.particles()["east"].shape == (30000,)


def _row(name, s):
    """`rewag_localize::output::table_row` in Python."""
    conv = "–" if s["convergence_step"] is None else str(s["convergence_step"])
    return (f"| {name:<34} | {s['final_error']:>15.1f} | {s['final_spread']:>13.1f} "
            f"| {conv:>20} | {s['average_error']:>17.1f} |")


def test_eval_runs_the_clis_experiment(model, tmp_path):
    """rewag.eval.run gives the rows `rewag eval` prints (KITTI-like, 34
    frames), reporting each drive as it ends."""
    import rewag.eval

    seen = []
    arms = rewag.eval.run("kitti", model, runs=2, particles=5000, out=tmp_path,
                          on_drive=lambda arm, d: seen.append((arm, d["run"])))
    assert [a["name"] for a in arms] == ["KITTI-like"]
    arm = arms[0]
    assert seen == [("KITTI-like", 0), ("KITTI-like", 1)]
    assert [d["steps"] for d in arm["drives"]] == [34, 34]
    o = subprocess.run(
        [str(CLI), "eval", "kitti", "--runs", "2", "--particles", "5000", "--out", str(tmp_path)],
        check=True, capture_output=True, text=True,
    )
    for d in arm["drives"]:
        assert _row(f"KITTI-like, drive {d['run']}", d) in o.stdout, o.stdout
    assert _row("**KITTI-like, mean**", arm["mean"]) in o.stdout, o.stdout
    with pytest.raises(ValueError, match="unknown experiment"):
        rewag.eval.run("c2", model)
    with pytest.raises(ValueError, match="runs"):
        rewag.eval.run("kitti", model, runs=0)
