"""Every stage on a sea this project did not make: ANUGA's run of oblique swell over a barred, dry beach.

The file and the script that made it are in tests/corpus/ and tools/coastal_anuga.py; the figures are
checked against the output heights (see tests/corpus_checks.py), so the add-on's own masks cannot pass them.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import corpus_checks as cc  # noqa: E402

from swell_addon import pipeline, skeleton  # noqa: E402
from swell_addon.errors import SwellInputError  # noqa: E402


@pytest.fixture(scope="module")
def coastal():
    z = np.load(cc.COASTAL)
    return z["heights"], z["land"]


@pytest.fixture(scope="module", params=["land array", "plateau only"])
def coastal_run(request, coastal):
    heights, land = coastal
    return cc.run_case(heights, land=land if request.param == "land array" else None)


def test_every_crest_is_its_own_region_and_no_frame_is_dropped(coastal):
    heights, land = coastal
    spacing = skeleton.wavelength(heights, ~land)
    assert 15 <= spacing <= 40  # the crests are ~27 cells (40 m) apart offshore
    narrow = []
    for given in (land, None):
        res = skeleton.extract(heights, land=given)
        for t in range(len(heights)):
            lab = res.labels[t]
            assert not (lab[land[t]] > 0).any()  # the dry beach is never part of a wave
            ids = np.unique(lab[lab > 0])
            assert len(ids) >= 5, t  # six to eight crests in view: none dropped, none merged into one blob
            assert (lab > 0).mean() < 0.45, t
            for w in ids:  # one crest per region: no row of it reaches across to the next crest
                cells = lab == w
                rows = np.flatnonzero(cells.any(axis=1))
                cols = np.where(cells[rows], np.arange(cells.shape[1]), -1)
                extent = cols.max(axis=1) - np.where(cells[rows], cols, 10**6).min(axis=1)
                narrow.extend(extent < 0.75 * spacing)
    # where two crests meet near the inlet a region can join them for a few rows: 3% of region rows at HEAD
    assert np.mean(narrow) >= 0.95, np.mean(narrow)


def test_a_crest_keeps_its_id_for_its_whole_life(coastal):
    heights, land = coastal
    res = skeleton.extract(heights, land=land)
    lives = sorted((len(res.frames_of(w)) for w in res.skeletons), reverse=True)
    # crests travel ~1/3 of their spacing a frame here; at least four are followed through all 48 frames
    assert lives[3] == len(heights), lives[:6]


def test_crest_lands_on_the_curve_without_tearing_and_decays_away(coastal_run):
    f = coastal_run
    assert f["moved"] == f["wave"] and f["moved_frames"] >= f["frames"] - 2, f
    assert f["crest_median_cells"] <= 1.5 and f["crest_within_3"] >= 0.9, f
    assert f["lap_mean_max"] <= 1.5 and f["lap_spike_max"] <= 2.0, f
    assert f["decay_lap_mean"] <= 1.5 and f["decay_lap_spike"] <= 2.0, f


def test_a_run_that_would_bend_nothing_is_an_error(coastal):
    heights, land = coastal
    sk = skeleton.extract(heights, land=land)
    wave = cc.longest_lived(sk, 12)
    ok = ~np.isnan(sk.skeletons[wave][0])
    on_the_crest = np.where(ok, sk.skeletons[wave][0], np.nan)
    # a curve lying on the beach, which no crest crosses
    beach = np.where(ok, heights.shape[2] - 3.0, np.nan)
    with pytest.raises(SwellInputError):
        pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=12), target=beach, skeleton_result=sk)
    # a wave that is lost before the deformation ends: the message names the frame
    short = pipeline.SwellParams(deform_frames=200)
    res_sk = skeleton.SkeletonResult(labels=sk.labels.copy(), skeletons=dict(sk.skeletons), primary=sk.primary)
    res_sk.labels[30:][res_sk.labels[30:] == wave] = 0
    res_sk.skeletons[wave] = sk.skeletons[wave].copy()
    res_sk.skeletons[wave][30:] = np.nan
    with pytest.raises(SwellInputError, match="lost in frame 30"):
        pipeline.synthesize(heights, short, target=on_the_crest + 3, skeleton_result=res_sk)


def test_cli_reports_which_wave_moved_and_exits_2_when_nothing_would(tmp_path, coastal):
    from swell_addon.cli import main

    heights, land = coastal
    sk = skeleton.extract(heights, land=land)
    wave = cc.longest_lived(sk, 12)
    target = cc.target_for(sk.skeletons, wave)
    rows = np.flatnonzero(~np.isnan(target))
    (tmp_path / "t.json").write_text(json.dumps({"points": [[float(target[r]), float(r)] for r in rows]}))
    args = ["synth", "--heights", str(cc.COASTAL), "--target", str(tmp_path / "t.json"), "--deform-frames", "12",
            "--out", str(tmp_path / "o.npz"), "--json"]
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(args) == 0
    report = json.loads(out.getvalue().strip().splitlines()[-1])
    assert report["moved"] == wave and report["moved_frames"] >= 40
    assert {"frames", "shape", "seconds"} <= set(report)
    (tmp_path / "b.json").write_text(json.dumps({"points": [[173.0, 0.0], [173.0, 143.0]]}))
    args[4] = str(tmp_path / "b.json")
    assert main(args) == 2
