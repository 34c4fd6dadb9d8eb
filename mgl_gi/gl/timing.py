"""GL timer queries per pass (GL_TIME_ELAPSED), read after the frame so nothing stalls mid-frame."""
from __future__ import annotations

import time
from contextlib import contextmanager


class PassTimer:
    """Collects one elapsed-time query per pass name for the current frame.

    On a GPU, GL_TIME_ELAPSED queries measure the GPU's own time without stalls.
    Mesa's llvmpipe answers them with ~0 ns (its work runs at the flush, outside
    the query), so on software renderers each pass is timed on the CPU between
    two glFinish calls instead. `method` says which one is in use.
    """

    def __init__(self, ctx, enabled: bool = True, use_queries: bool | None = None):
        from .context import is_software_renderer
        self.ctx, self.enabled = ctx, enabled
        self._pending: list[tuple[str, object]] = []
        # moderngl's queries cannot be released: each is made once and reused every frame
        self._queries: dict[str, list] = {}
        self._used: dict[str, int] = {}
        self._cpu: dict[str, float] = {}
        self._supported = (not is_software_renderer(ctx)) if use_queries is None else use_queries
        self.method = "gl_timer_query" if self._supported else "cpu_finish"

    @contextmanager
    def measure(self, name: str, cpu: bool = False):
        """Times the block as pass `name`; cpu=True: always on the CPU (for a pass that is CPU work)."""
        if not self.enabled:
            yield
            return
        query = None
        if self._supported and not cpu:
            try:
                query = self._query(name)
            except Exception:
                self._supported = False
        if query is None:                  # no timer queries: CPU time around a finish
            self.ctx.finish()
            t0 = time.perf_counter()
            yield
            self.ctx.finish()
            self._cpu[name] = self._cpu.get(name, 0.0) + (time.perf_counter() - t0) * 1e3
            return
        with query:
            yield
        self._pending.append((name, query))

    def _query(self, name: str):
        """The next unused timer query of pass `name` this frame (made on first need)."""
        made, i = self._queries.setdefault(name, []), self._used.get(name, 0)
        if i == len(made):
            made.append(self.ctx.query(time=True))
        self._used[name] = i + 1
        return made[i]

    def collect(self) -> dict[str, float]:
        """Milliseconds per pass for the frame (summed when a pass ran more than once)."""
        out = dict(self._cpu)
        for name, q in self._pending:
            out[name] = out.get(name, 0.0) + q.elapsed / 1e6
        self._pending.clear()
        self._cpu = {}
        self._used.clear()
        return out
