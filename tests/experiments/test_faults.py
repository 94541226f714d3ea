"""The fault campaign's parts (experiments/faults.py, `make faults`): garbling is counted against
what was sent, the fuzzer's crashes are untyped exceptions, the table has every column."""

from __future__ import annotations

from experiments import faults


def test_garbling_counts_every_corrupted_telegram_and_loses_none() -> None:
    row = faults.garbling(0.05, 600, seed=3)
    details = row.details
    assert row.injected == details["garbled"] > 10  # about 5 % of 600
    assert details["held_back"] + details["corrupted_but_words_intact"] == row.injected
    assert row.survived == 600 and row.lost == 0 and row.crashes == 0
    assert details["parser"]["crc_failures"] + details["parser"]["bad_headers"] > 0


def test_the_fuzzer_raises_nothing_untyped_and_stays_bounded() -> None:
    row = faults.fuzz(0.5, seed=1)
    assert row.injected > 0 and row.crashes == 0 and row.survived == row.injected
    assert row.details["max_buffer"] <= 820


def test_the_table_and_the_refusal(tmp_path, capsys) -> None:
    text = faults.format_table([faults.Row("x", 3, 2, 1, 0, "note")])
    assert text.splitlines()[0].split()[:5] == ["fault", "injected", "survived", "lost", "crashes"]
    assert "note" in text.splitlines()[-1]
    out = tmp_path / "faults.json"
    out.write_text("{}")
    assert faults.main(["--out", str(out)]) == 2
    assert f"{out}: exists; pass --force" in capsys.readouterr().err
