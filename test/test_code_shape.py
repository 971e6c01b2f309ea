"""The code's shape (issue 8): no function outside test/ is longer than 80 lines (tools/function_lengths.py)."""

import importlib.util

from conftest import ROOT

LIMIT = 80


def _function_lengths():
    spec = importlib.util.spec_from_file_location("function_lengths", ROOT / "tools" / "function_lengths.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_no_function_outside_test_is_longer_than_80_lines():
    over = _function_lengths().longer_than(LIMIT, ROOT)
    assert not over, f"{len(over)} function(s) longer than {LIMIT} lines:\n" + "\n".join(map(str, over))


def test_the_measure_counts_def_to_last_line_and_qualifies_methods(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "m.py").write_text(
        "@decorator\ndef f():\n    x = 1\n    return x\n\n\nclass C:\n    def g(self):\n        def h():\n"
        "            pass\n        return h\n"
    )
    (tmp_path / "test").mkdir()
    (tmp_path / "test" / "test_long.py").write_text("def t():\n" + "    pass\n" * 200)
    got = {(f.path, f.name): f.lines for f in _function_lengths().measure(tmp_path)}
    assert got == {("pkg/m.py", "f"): 3, ("pkg/m.py", "C.g"): 4, ("pkg/m.py", "C.g.h"): 2}
