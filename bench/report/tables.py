"""Labels and Markdown for result tables; the tables themselves are built in ``bench.report.run_report``."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd


def setting_labels(df: pd.DataFrame) -> pd.Series:
    """'model / method [p=v ...]': the method parameters that vary within the run are named."""
    varying: dict[str, set] = {}
    parsed = df["method_params"].fillna("{}").map(json.loads)
    for method, group in parsed.groupby(df["method_label"]):
        keys = set().union(*[set(p) for p in group])
        varying[method] = {k for k in keys if len({json.dumps(p.get(k)) for p in group}) > 1}
    def label(i):
        p, m = parsed.iloc[i], df["method_label"].iloc[i]
        extra = " ".join(f"{k}={p[k]}" for k in sorted(varying.get(m, ())))
        return f"{df['model'].iloc[i]} / {m}" + (f" [{extra}]" if extra else "")
    return pd.Series([label(i) for i in range(len(df))], index=df.index)


def level_label(level_json: str) -> str:
    level = json.loads(level_json) if isinstance(level_json, str) and level_json else {}
    return ", ".join(f"{k}={v}" for k, v in level.items()) or "-"


def markdown(df: pd.DataFrame, floatfmt: str = "{:.4g}") -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(map(str, cols)) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            if isinstance(v, (float, np.floating)):
                cells.append("" if np.isnan(v) else floatfmt.format(v))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
