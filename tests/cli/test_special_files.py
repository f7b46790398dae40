"""Inputs that are not regular files: a FIFO blocks whoever opens it for reading until a
writer comes, a device such as /dev/zero never ends. Each verb refuses them in one line
before it opens them, as it refuses a text file too large to be a mission or a spec."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from apf_mav.cli import main
from apf_mav.files import MAX_TEXT_BYTES

#: Each verb that reads a file given on its command line, and what it calls that file.
VERBS = [
    (["check"], "a mission file"),
    (["plan"], "a mission file"),
    (["fly", "--mock"], "a mission file"),
    (["replay"], "a telemetry log"),
    (["sweep"], "a sweep spec"),
]


def _run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out + err


@pytest.mark.timeout(30)  # a FIFO opened for reading would block here forever
@pytest.mark.parametrize(("verb", "what"), VERBS, ids=[v[0][0] for v in VERBS])
def test_a_fifo_is_refused_without_being_opened(
    verb: list[str], what: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    code, text = _run(capsys, [*verb, str(fifo)])
    assert code == 1
    assert f"{fifo}: is a FIFO (named pipe), not {what}" in text
    assert "Traceback" not in text and len(text.strip().splitlines()) == 1, text


@pytest.mark.timeout(30)  # /dev/zero read to its end would never return
@pytest.mark.skipif(not Path("/dev/zero").is_char_device(), reason="no /dev/zero here")
@pytest.mark.parametrize(("verb", "what"), VERBS, ids=[v[0][0] for v in VERBS])
def test_a_device_is_refused(
    verb: list[str], what: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, text = _run(capsys, [*verb, "/dev/zero"])
    assert code == 1
    assert f"/dev/zero: is a character device, not {what}" in text
    assert len(text.strip().splitlines()) == 1, text


@pytest.mark.parametrize(("verb", "what"), [v for v in VERBS if v[1] != "a telemetry log"])
def test_a_text_input_too_large_is_refused_before_it_is_read(
    verb: list[str], what: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    big = tmp_path / "big.yaml"
    with big.open("wb") as f:  # sparse: no 16 MiB written
        f.truncate(MAX_TEXT_BYTES + 1)
    code, text = _run(capsys, [*verb, str(big)])
    assert code == 1
    assert f"{big}: is {MAX_TEXT_BYTES + 1:,} bytes: larger than {what} can be" in text
    assert len(text.strip().splitlines()) == 1, text
