"""`bgdsl.atomic.write_csv`: the numpy fast path for float tables writes exactly what pandas writes
(the same header quoting, 12 significant digits, inf, signed zero), and frames it cannot take
(NaN, text columns) go through pandas."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest

from bgdsl.atomic import write_csv


def _pandas(df: pd.DataFrame) -> str:
    out = io.StringIO()
    df.to_csv(out, index=False, float_format="%.12g")
    return out.getvalue()


@pytest.mark.parametrize("df", [
    pd.DataFrame({"time": [0.0, 1e-3, 1 / 3], "a,b": [1e-300, 2.5, -3.0], 'q"x': [np.inf, 1.0, -np.inf],
                  "M.e": [1.23456789012345, 0.0, -0.0]}),
    pd.DataFrame(np.random.default_rng(1).normal(size=(50, 40)) * 1e6, columns=[f"c{i}" for i in range(40)]),
    pd.DataFrame({"t": [0.0, 1.0], "x": [np.nan, 2.0]}),  # NaN: pandas writes an empty cell
    pd.DataFrame({"name": ["a", "b"], "v": [1.0, 2.0]}),  # text: pandas
])
def test_fast_csv_is_the_pandas_text(tmp_path, df):
    path = tmp_path / "t.csv"
    write_csv(df, path)
    assert path.read_text(encoding="utf-8") == _pandas(df)
