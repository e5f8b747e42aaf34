"""What a notebook measured: shown to the student in one line, and kept in the cell's output.

A notebook's text must not state a result it did not measure. Where a cell measures the point of its
section (the mixture beats the single Gaussian, diffusion beats MSE, DAgger beats behavior cloning), it
calls :func:`show_measured`, which prints the numbers and stores them in the executed notebook as a JSON
part of the cell's output (:data:`MIME`). The kit's tests read them back with :func:`measured_in` and
assert that the notebook, in the profile it ran, shows its point::

    show_measured("gmm_vs_gaussian", gmm=res_k5.success_rate, gaussian=res_k1.success_rate)
    # prints: measured gmm_vs_gaussian: gmm 0.85, gaussian 0
"""

from __future__ import annotations

import math
from typing import Any

MIME = "application/vnd.course-il.measured+json"


def _fmt(value: Any) -> str:
    if isinstance(value, float) and math.isfinite(value):
        return f"{value:.3g}"
    return str(value)


def show_measured(name: str, **numbers: float | int | str) -> dict[str, Any]:
    """Print ``measured NAME: key value, ...`` and, in a notebook, keep the numbers in the output."""
    if not name or not numbers:
        raise ValueError("show_measured needs a name and at least one number, e.g. show_measured('x', gmm=0.9)")
    record = {k: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v) for k, v in numbers.items()}
    line = f"measured {name}: " + ", ".join(f"{k} {_fmt(v)}" for k, v in record.items())
    shell = None
    try:
        from IPython import get_ipython

        shell = get_ipython()
    except ImportError:
        pass
    if shell is not None and getattr(shell, "kernel", None) is not None:
        from IPython.display import display

        display({"text/plain": line, MIME: {"name": name, **record}}, raw=True)
    else:
        print(line)
    return record


def measured_in(nb: Any) -> dict[str, dict[str, Any]]:
    """``{name: numbers}`` of every :func:`show_measured` in an executed notebook (an nbformat node or
    its dict); a name measured twice keeps its last numbers."""
    found: dict[str, dict[str, Any]] = {}
    for cell in nb["cells"]:
        for out in cell.get("outputs", []) if cell.get("cell_type") == "code" else []:
            data = out.get("data", {}) if out.get("output_type") in ("display_data", "execute_result") else {}
            if MIME in data:
                record = dict(data[MIME])
                found[record.pop("name")] = record
    return found


__all__ = ["MIME", "measured_in", "show_measured"]
