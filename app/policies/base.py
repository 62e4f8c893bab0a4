"""The `Policy` protocol: observation + mWORD result in, pixel action out.

A new policy (the thesis's future learned one, say) is one module in `app/policies/` that
defines a class with a `name` and `decide`, and a module-level `POLICY = ThatClass`. It then shows
up in `mword trial --policy`, `mword bench --policies` and the console's policy choice.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from perception import MwordConfig, MwordResult

from ..actions import PixelAction


@runtime_checkable
class Policy(Protocol):
    name: str

    def decide(self, image: np.ndarray, result: MwordResult) -> PixelAction:
        """Choose the next push from the current frame (BGR) and mWORD's analysis of it.

        Raise `app.actions.ActionError` when there is nothing sensible to do.
        """
        ...


class PolicyFactory(Protocol):
    def __call__(self, config: MwordConfig, seed: int) -> Policy: ...
