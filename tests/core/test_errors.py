"""The one-line error text that every user-facing message quotes from a library's exception."""

import pickle

from mpbench.core.errors import DataError, first_line


def test_first_line_names_the_root_cause_in_one_line():
    try:
        try:
            raise ValueError("\x1b[31mbad header:\x1b[0m\n  column 'x' missing\nmore detail")
        except ValueError as inner:
            raise RuntimeError("wrapper") from inner
    except RuntimeError as e:
        assert first_line(e) == "ValueError: bad header: column 'x' missing"


def test_first_line_is_bounded_and_survives_empty_text():
    assert first_line(KeyError()) == "KeyError"
    assert len(first_line(OSError("x" * 1000))) == 300


def test_data_error_pickles_with_its_kind():
    e = pickle.loads(pickle.dumps(DataError("a.csv", "empty file")))
    assert (e.path, e.kind, str(e)) == ("a.csv", "empty file", "a.csv: empty file")
