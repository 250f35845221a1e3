"""Environment-agnostic DDPG for Gymnasium envs with Box observation and action spaces."""
import importlib

# Each name is imported from its module on first use (PEP 562), so that reading the
# configuration (a CLI's --help, or a refusal of a bad flag) does not wait ~2 s for torch.
_MODULE_OF = {
    "ReplayBatch": "buffer", "ReplayBuffer": "buffer", "DDPGConfig": "config", "DDPG": "ddpg",
    "ActionNoise": "noise", "GaussianNoise": "noise", "OrnsteinUhlenbeckNoise": "noise", "ZeroNoise": "noise",
    "make_noise": "noise",
}
__all__ = list(_MODULE_OF)


def __getattr__(name: str):
    if name not in _MODULE_OF:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_MODULE_OF[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
