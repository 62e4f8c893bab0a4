"""Policy discovery: every module here with a `POLICY` class is available by its `name`."""

from __future__ import annotations

import importlib
import pkgutil

from perception.errors import ConfigError

from .base import Observation, Policy, PolicyContext, PolicyFactory

HUMAN = "human"


def available_policies() -> dict[str, PolicyFactory]:
    found: dict[str, PolicyFactory] = {}
    for module_info in pkgutil.iter_modules(__path__):
        module = importlib.import_module(f"{__name__}.{module_info.name}")
        factory = getattr(module, "POLICY", None)
        if factory is not None:
            found[factory.name] = factory
    return dict(sorted(found.items()))


def policy_factory(name: str) -> PolicyFactory:
    """The named policy's factory (ConfigError for an unknown name)."""
    policies = available_policies()
    if name not in policies:
        raise ConfigError(f"unknown policy {name!r}: choose one of {', '.join(policies)}")
    return policies[name]


def make_policy(name: str, context: PolicyContext) -> Policy:
    """The named policy for one trial (ConfigError for an unknown name or a rig it cannot act on)."""
    return policy_factory(name)(context)


__all__ = ["HUMAN", "Observation", "Policy", "PolicyContext", "available_policies", "make_policy"]
