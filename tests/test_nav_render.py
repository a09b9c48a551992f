"""bsg show-episode: a PNG of the nav graph with reference and predicted paths, deterministic bytes."""

from bsg.cli import main as bsg
from bsg.nav.submission import write_submission
from bsg.nav.toy import write_line_world


def test_show_episode_png(tmp_path, capsys):
    write_line_world(tmp_path)
    preds = tmp_path / "p.json"
    write_submission(preds, [{"instr_id": "1_7_0", "trajectory": [["v0", 0, 0], ["v1", 0, 0]], "predObjId": 8}])
    args = ["show-episode", "--data", str(tmp_path), "--dataset", "reverie", "--split", "val_seen",
            "--instr-id", "1_7_0", "--preds", str(preds)]
    assert bsg(args + ["-o", str(tmp_path / "a.png")]) == 0
    assert bsg(args + ["-o", str(tmp_path / "b.png")]) == 0
    png = (tmp_path / "a.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert png == (tmp_path / "b.png").read_bytes()
    assert bsg(["show-episode", "--data", str(tmp_path), "--dataset", "r2r", "--split", "val_seen",
                "--instr-id", "0_0", "-o", str(tmp_path / "c.png")]) == 0
    capsys.readouterr()
    assert bsg(["show-episode", "--data", str(tmp_path), "--dataset", "r2r", "--split", "val_seen",
                "--instr-id", "9_9", "-o", str(tmp_path / "d.png")]) == 2
    assert "instruction '9_9' is not in R2R_val_seen.json" in capsys.readouterr().err


def test_episode_scores_follow_the_units_rule():
    from bsg.nav.render import score_line

    line = score_line({"ne": 5.632, "tl": 9.58, "sr": 0.3, "spl": 0.2535, "ndtw": 1.0, "cls": 0.4})
    assert line == "NE 5.63 m  TL 9.58 m  SR 30.0 %  SPL 25.4 %  nDTW 100.0 %"
