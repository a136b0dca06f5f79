"""The command line: the contract in the README's "Command line", one clear line for every bad input (its table)."""

import json

import numpy as np
import pytest

from swell_addon import cli, memory
from swell_addon.heightfield import save_exr_sequence


@pytest.fixture(scope="module")
def sample_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("sample")
    assert cli.main(["sample", "--out", str(d), "--size", "144x176", "--frames", "6"]) == 0
    return d


def run(args, capsys):
    code = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_sample_writes_heights_frames_and_truth(sample_dir):
    with np.load(sample_dir / "heights.npz") as z:
        assert z["heights"].shape == (6, 144, 176) and z["heights"].dtype == np.float32
    with np.load(sample_dir / "truth.npz") as z:
        assert z["crest"].shape == (6, 144)
    assert len(list((sample_dir / "frames").glob("frame_*.png"))) == 6


def test_synth_json_contract(sample_dir, tmp_path, capsys):
    tgt = tmp_path / "t.json"
    tgt.write_text(json.dumps({"points": [[90, 8], [99, 72], [90, 136]]}))
    code, out, _ = run(["synth", "--heights", sample_dir / "heights.npz", "--frames", sample_dir / "frames",
                        "--target", tgt, "--deform-frames", "3", "--decay-ratio", "0.5", "--out",
                        tmp_path / "o.npz", "--json"], capsys)
    assert code == 0
    rec = json.loads(out.strip().splitlines()[-1])
    assert rec["frames"] == 6 and rec["shape"] == [6, 144, 176]
    assert set(rec["seconds"]) == {"load", "skeleton", "deform", "holefill", "decay", "total"}
    assert rec["moved"] > 0 and rec["moved_frames"] > 0 and rec["faint_frames"] == []
    with np.load(tmp_path / "o.npz") as z:
        assert z["heights"].shape == (6, 144, 176) and z["masks"].dtype == bool and z["skeletons"].shape == (6, 144)


def test_skeleton_command(sample_dir, tmp_path, capsys):
    code, out, _ = run(["skeleton", "--heights", sample_dir / "heights.npz", "--out", tmp_path / "s.npz",
                        "--json"], capsys)
    assert code == 0 and json.loads(out.splitlines()[-1])["frames"] == 6
    with np.load(tmp_path / "s.npz") as z:
        assert z["labels"].dtype == np.int32 and z["masks"].any()


def _bad_heights(tmp_path, kind):
    p = tmp_path / "h.npy"
    if kind == "2d":
        np.save(p, np.zeros((8, 8), np.float32))
    elif kind == "empty":
        np.save(p, np.zeros((0, 8, 8), np.float32))
    elif kind == "dtype":
        np.save(p, np.full((2, 8, 8), "a"))
    elif kind == "nan":
        a = np.zeros((3, 8, 8), np.float32)
        a[2, 0, 0] = np.inf
        np.save(p, a)
    elif kind == "pickle":
        np.save(p, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    elif kind == "noheights":
        p = tmp_path / "h.npz"
        np.savez(p, depth=np.zeros((2, 8, 8)))
    elif kind == "pickle_npz":
        p = tmp_path / "h.npz"
        np.savez(p, heights=np.array([None], dtype=object))
    elif kind == "random":
        p = tmp_path / "h.npz"
        p.write_bytes(np.random.default_rng(0).bytes(300))
    elif kind == "missing":
        p = tmp_path / "nope.npz"
    elif kind == "truncated_exr":
        p = tmp_path / "exr"
        save_exr_sequence(p, np.zeros((2, 9, 9), np.float32))
        f = sorted(p.glob("*.exr"))[1]
        f.write_bytes(f.read_bytes()[:50])
    elif kind == "not_exr":
        p = tmp_path / "exr"
        save_exr_sequence(p, np.zeros((1, 9, 9), np.float32))
        (p / "height_0002.exr").write_text("hello")
    elif kind == "exr_sizes":
        p = tmp_path / "exr"
        save_exr_sequence(p, np.zeros((1, 9, 9), np.float32), prefix="a_")
        save_exr_sequence(p, np.zeros((1, 10, 9), np.float32), prefix="b_")
    return p


@pytest.mark.parametrize("kind, message", [
    ("missing", "no such file"),
    ("2d", "must be a \\(frames, rows, columns\\) array"),
    ("empty", "no frames"),
    ("dtype", "must be numeric"),
    ("nan", "frame 2 has NaN or infinite"),
    ("pickle", "pickled objects"),
    ("pickle_npz", "pickled objects"),
    ("noheights", "no array named 'heights'"),
    ("random", "not a readable .npz"),
    ("truncated_exr", "not a readable EXR"),
    ("not_exr", "not a readable EXR"),
    ("exr_sizes", "frame 1 is 10x9"),
])
def test_bad_heights_exit_2_with_one_line(tmp_path, capsys, kind, message):
    p = _bad_heights(tmp_path, kind)
    code, _, err = run(["synth", "--heights", p, "--out", tmp_path / "o.npz"], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(p.name) in lines[0]
    assert pytest.importorskip("re").search(message, lines[0]), lines[0]


@pytest.mark.parametrize("content, message", [
    ('{"points": []}', "no points"),
    ("{not json", "not valid JSON"),
    ('{"points": [[900, 1], [950, 50]]}', "misses the 144x176 grid"),
    ('{"points": [["a", 1]]}', "number pairs"),
    ("[1, 2]", "expected an object"),
])
def test_bad_target_json(sample_dir, tmp_path, capsys, content, message):
    t = tmp_path / "t.json"
    t.write_text(content)
    code, _, err = run(["synth", "--heights", sample_dir / "heights.npz", "--target", t, "--out",
                        tmp_path / "o.npz"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err and "t.json" in err


@pytest.mark.parametrize("args, message", [
    (["--decay-ratio", "1.5"], "--decay-ratio must be in [0, 1], got 1.5"),
    (["--window", "8"], "window must be an odd integer >= 3, got 8"),
    (["--window", "-3"], "window must be an odd integer >= 3, got -3"),
    (["--alpha", "2"], "alpha must be in [0, 1], got 2.0"),
])
def test_out_of_range_parameters(sample_dir, tmp_path, capsys, args, message):
    code, _, err = run(["synth", "--heights", sample_dir / "heights.npz", *args, "--out", tmp_path / "o.npz"],
                       capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_video_that_does_not_match(sample_dir, tmp_path, capsys):
    frames = tmp_path / "frames"
    frames.mkdir()
    for f in sorted((sample_dir / "frames").glob("*.png"))[:4]:
        (frames / f.name).write_bytes(f.read_bytes())
    code, _, err = run(["synth", "--heights", sample_dir / "heights.npz", "--frames", frames, "--out",
                        tmp_path / "o.npz"], capsys)
    assert code == 2 and "4 video frames, but the height field has 6" in err

    from PIL import Image

    for f in frames.glob("*.png"):
        Image.new("L", (50, 40)).save(f)
    for i in (5, 6):
        Image.new("L", (50, 40)).save(frames / f"frame_{i:04d}.png")
    code, _, err = run(["synth", "--heights", sample_dir / "heights.npz", "--frames", frames, "--out",
                        tmp_path / "o.npz"], capsys)
    assert code == 2 and "does not match the 144x176 grid by a whole factor" in err


def test_unwritable_output(sample_dir, tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    code, _, err = run(["synth", "--heights", sample_dir / "heights.npz", "--out", blocker / "sub" / "o.npz"],
                       capsys)
    assert code == 2 and "cannot create output folder" in err and len(err.strip().splitlines()) == 1


def test_job_larger_than_free_memory_is_refused_up_front(sample_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(memory, "available_memory", lambda: 1024)
    code, _, err = run(["synth", "--heights", sample_dir / "heights.npz", "--out", tmp_path / "o.npz"], capsys)
    assert code == 2 and "job needs about" in err and "GiB of memory is free" in err


def test_bad_arguments_exit_2(capsys):
    code = None
    with pytest.raises(SystemExit) as e:
        cli.main(["synth"])
    code = e.value.code
    assert code == 2


def _synth_in_a_process_of_its_own(sample_dir, tmp_path, name, seed):
    import subprocess
    import sys
    from pathlib import Path

    tgt = tmp_path / "t.json"
    tgt.write_text(json.dumps({"points": [[90, 8], [99, 72], [90, 136]]}))
    out = tmp_path / f"{name}.npz"
    root = Path(__file__).resolve().parents[2]
    subprocess.run([sys.executable, "-m", "swell_addon", "synth", "--heights", str(sample_dir / "heights.npz"),
                    "--target", str(tgt), "--deform-frames", "3", "--seed", str(seed), "--out", str(out)],
                   cwd=root, check=True, capture_output=True)
    with np.load(out) as z:
        return z["heights"]


def test_a_seed_gives_the_same_fill_in_every_process_and_another_seed_another_fill(sample_dir, tmp_path):
    a = _synth_in_a_process_of_its_own(sample_dir, tmp_path, "a", seed=0)
    b = _synth_in_a_process_of_its_own(sample_dir, tmp_path, "b", seed=0)
    c = _synth_in_a_process_of_its_own(sample_dir, tmp_path, "c", seed=7)
    np.testing.assert_array_equal(a, b)  # bitwise, across processes
    changed = np.abs(a - c) > 1e-6
    assert changed[3:].mean() > 0.005  # another seed, another fill in every bent frame ...
    assert changed.mean() < 0.25  # ... and only there: the seed is the fill's, nothing else moves
    assert not changed[0].any()  # frame 0 is not bent: no fill, nothing the seed could change


def test_synth_reads_and_writes_folders_of_exr_frames(sample_dir, tmp_path, capsys):
    from swell_addon.heightfield import load_heights

    with np.load(sample_dir / "heights.npz") as z:
        heights = z["heights"]
    save_exr_sequence(tmp_path / "in", heights, prefix="frame_")
    args = ["synth", "--heights", tmp_path / "in", "--deform-frames", "3", "--decay-ratio", "0.5"]
    assert run([*args, "--out", tmp_path / "o.npz"], capsys)[0] == 0
    out = tmp_path / "out"
    (out).mkdir()
    for i in (1, 2, 9):  # a longer earlier run's frames: replaced, and the ones past this shot removed
        (out / f"frame_{i:04d}.exr").write_bytes(b"old")
    assert run([*args, "--out", out], capsys)[0] == 0
    assert sorted(p.name for p in out.iterdir()) == [f"frame_{i:04d}.exr" for i in range(1, 7)]
    with np.load(tmp_path / "o.npz") as z:
        np.testing.assert_array_equal(load_heights(out).heights, z["heights"])  # the same result either way


def test_synth_never_writes_into_a_folder_of_other_files(sample_dir, tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    code, _, err = run(["synth", "--heights", sample_dir / "heights.npz", "--out", out], capsys)
    assert code == 2 and "holds other files (notes.txt)" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_synth_streams_a_folder_or_npy_to_a_folder_with_the_same_frames_and_json(sample_dir, tmp_path, capsys):
    from swell_addon.heightfield import load_heights

    with np.load(sample_dir / "heights.npz") as z:
        heights = z["heights"]
    save_exr_sequence(tmp_path / "in", heights, prefix="frame_")
    np.save(tmp_path / "in.npy", heights)
    tgt = tmp_path / "t.json"
    tgt.write_text(json.dumps({"points": [[90, 8], [99, 72], [90, 136]]}))
    common = ["--target", tgt, "--deform-frames", "3", "--decay-ratio", "0.5", "--json"]
    code, out, _ = run(["synth", "--heights", sample_dir / "heights.npz", *common, "--out", tmp_path / "o.npz"], capsys)
    whole = json.loads(out.strip().splitlines()[-1])
    for name, source in (("exr", tmp_path / "in"), ("npy", tmp_path / "in.npy")):
        code, out, _ = run(["synth", "--heights", source, *common, "--out", tmp_path / name], capsys)
        assert code == 0
        rec = json.loads(out.strip().splitlines()[-1])
        assert set(rec) == set(whole) and (rec["moved"], rec["moved_frames"]) == (whole["moved"], whole["moved_frames"])
        assert rec["moved"] > 0 and set(rec["seconds"]) == set(whole["seconds"])
        with np.load(tmp_path / "o.npz") as z:
            np.testing.assert_array_equal(load_heights(tmp_path / name).heights, z["heights"])


def test_a_streamed_folder_with_a_frame_of_another_size_exits_2_naming_it(sample_dir, tmp_path, capsys):
    with np.load(sample_dir / "heights.npz") as z:
        heights = z["heights"]
    save_exr_sequence(tmp_path / "in", heights, prefix="frame_")
    save_exr_sequence(tmp_path / "odd", heights[:1, :40, :50], prefix="frame_", start=4)
    (tmp_path / "odd" / "frame_0004.exr").replace(tmp_path / "in" / "frame_0004.exr")
    code, _, err = run(["synth", "--heights", tmp_path / "in", "--out", tmp_path / "out"], capsys)
    assert code == 2 and "frame_0004.exr: frame 3 is 40x50" in err and len(err.strip().splitlines()) == 1


def test_synth_names_the_frames_its_crest_is_carried_onto_the_curve_only_faintly(tmp_path, capsys):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from corpus_checks import edge_crest_sea

    heights, _ = edge_crest_sea()  # a crest 2 cells from the grid's side: 28 cells in, it shows faintly
    np.savez(tmp_path / "edge.npz", heights=heights)
    tgt = tmp_path / "t.json"
    tgt.write_text(json.dumps({"points": [[30, 0], [30, 79]]}))
    common = ["--heights", tmp_path / "edge.npz", "--target", tgt, "--deform-frames", "3", "--json", "--out"]
    recs = []
    for out_path in (tmp_path / "o.npz", tmp_path / "frames"):  # whole, and streamed to EXR frames
        code, out, err = run(["synth", *common, out_path], capsys)
        assert code == 0
        rec = json.loads(out.strip().splitlines()[-1])
        faint = rec["faint_frames"]
        assert {3, 4, 5, 6, 7} <= set(faint) and rec["moved_frames"] + len(faint) == 7, rec
        assert err.strip() == (f"warning: wave {rec['moved']} is only faintly carried onto the target in frames "
                               f"{faint[0]}-7: it runs into another crest there, or the water it is moved from lies "
                               "past the grid's side"), err
        recs.append(rec)
    assert recs[0]["faint_frames"] == recs[1]["faint_frames"]
    # drawn so far in that no frame would show it: exit 2, naming the frames; streamed over the earlier run's
    # frames, it leaves them as they were (it wrote each frame over theirs as it went, the refusal coming last)
    before = {p.name: p.read_bytes() for p in (tmp_path / "frames").iterdir()}
    tgt.write_text(json.dumps({"points": [[60, 0], [60, 79]]}))
    for out_path in (tmp_path / "o2.npz", tmp_path / "frames"):
        code, _, err = run(["synth", *common, out_path], capsys)
        assert code == 2 and "would only faintly be carried onto the target in every frame it is bent in" in err, err
    assert {p.name: p.read_bytes() for p in (tmp_path / "frames").iterdir()} == before
    assert not any(p.name.endswith(".partial") for p in tmp_path.iterdir())  # no working folder left behind
