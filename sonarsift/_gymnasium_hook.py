"""Register the Gymnasium ids in any interpreter, the moment ``gymnasium`` is imported.

Gymnasium (since 1.0) loads no environment plugins, yet
``gymnasium.make("sonarsift/OfficeNav-v0")`` should work without importing
sonarsift first, including in worker processes started with ``spawn`` or
``forkserver``, which import nothing of the parent's. The wheel ships a
``sonarsift-gymnasium.pth`` that imports this module at interpreter start-up;
it imports nothing itself and only puts a finder on ``sys.meta_path`` that
waits for ``gymnasium``, lets it load, registers the ids (by string: the
simulator is not imported until an env is made) and removes itself.
"""

from __future__ import annotations

import sys


class _GymnasiumWatcher:
    """Meta-path finder that wraps the loader of ``gymnasium`` once."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "gymnasium":
            return None
        sys.meta_path[:] = [f for f in sys.meta_path if f is not self]
        from importlib.util import find_spec

        spec = find_spec(fullname)
        if spec is None or spec.loader is None:
            return spec
        loader = spec.loader
        exec_module = loader.exec_module

        def exec_and_register(module):
            exec_module(module)
            try:
                from sonarsift._gymnasium import register_envs

                register_envs()
            except Exception:  # a broken hook must never break `import gymnasium`
                pass

        loader.exec_module = exec_and_register
        return spec


def install() -> None:
    """Watch for ``gymnasium`` (or register now if it is already imported)."""
    if "gymnasium" in sys.modules:
        from sonarsift._gymnasium import register_envs

        register_envs()
    elif not any(isinstance(f, _GymnasiumWatcher) for f in sys.meta_path):
        sys.meta_path.insert(0, _GymnasiumWatcher())


install()
