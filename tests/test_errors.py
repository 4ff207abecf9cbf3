"""ConfigError's one line: field, value (shortened) and what is allowed."""

from pathlib import Path

from leadthrough.errors import ConfigError

LONG_DIR = "/tmp/" + "/".join(f"level{i:02d}" for i in range(12))


def test_a_long_path_keeps_its_end_which_names_the_file():
    message = str(ConfigError("--out", Path(LONG_DIR) / "program.toml", "is a file, not a directory"))
    field, value, allowed = message.split(" = ")[0], message.split(" = ")[1].rsplit(": ", 1)[0], message.rsplit(": ", 1)[1]
    assert field == "--out" and allowed == "is a file, not a directory"
    assert value.startswith("'...") and value.endswith("level11/program.toml'") and len(value) == 80


def test_a_long_value_that_is_no_path_keeps_its_start():
    message = str(ConfigError("name", "x" * 200, "must be at most 64 characters"))
    assert message == f"name = '{'x' * 76}...: must be at most 64 characters"


def test_a_short_value_is_shown_whole():
    assert str(ConfigError("--out", "a/b.toml", "is a file")) == "--out = 'a/b.toml': is a file"
