"""Every model by name, and `build_model(name, **kwargs)`, which rebuilds any of them from
the name and keyword arguments saved in a checkpoint.

The paper's classifiers (host.learning.networks) see raw RSSI windows; our closed-form
models (host.learning.closed_form) read running means. What each can do is declared by
its class (host.learning.model_kind.Capabilities).
"""

from __future__ import annotations

import inspect
from typing import Any

from host.core.errors import InputError, one_line
from host.learning.closed_form import Blend, ContextRidge, KernelFingerprint
from host.learning.model_kind import Capabilities, DistanceNet
from host.learning.networks import CNN, FCN, LSTM

MODELS: dict[str, type[DistanceNet]] = {
    "fcn": FCN,
    "cnn": CNN,
    "lstm": LSTM,
    "ctxridge": ContextRidge,
    "kernelfp": KernelFingerprint,
    "blend": Blend,
}


def capabilities(name: str) -> Capabilities:
    """What the model `name` can do (an unknown name: nothing beyond the basics)."""
    cls = MODELS.get(name)
    return cls.capabilities if cls is not None else Capabilities()


def build_model(name: str, **kwargs: Any) -> DistanceNet:
    """A fresh model by name; tuple-valued kwargs may arrive as lists (from JSON)."""
    try:
        cls = MODELS[name]
    except KeyError:
        raise InputError(f"unknown model {name!r} (have: {', '.join(MODELS)})") from None
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()}
    signature = inspect.signature(cls)
    unknown = sorted(set(kwargs) - set(signature.parameters))
    if unknown:
        raise InputError(f"model {name!r} takes no argument {', '.join(unknown)} (it takes: "
                         f"{', '.join(signature.parameters)})")
    try:
        model = cls(**kwargs)
    except (TypeError, ValueError, RuntimeError) as exc:
        raise InputError(f"model {name!r} cannot be built with {kwargs}: "
                         f"{one_line(exc, 160)}") from None
    # Every constructor argument, defaults included, so a checkpoint rebuilds the same
    # shape even if a default changes later.
    bound = signature.bind(**kwargs)
    bound.apply_defaults()
    model.build_kwargs = {k: list(v) if isinstance(v, tuple) else v
                          for k, v in bound.arguments.items()}
    return model
