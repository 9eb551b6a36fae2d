"""Review a recorded session: its streams, metadata and metrics, from Python or `hil review`.

The public API is :func:`open_session`; ``hil review`` is built on the same object, so what a
script computes and what the command prints agree.

    from hil.review import open_session

    s = open_session("out/paper-c.mcap")
    s.metrics["C_efficiency"]                       # same numbers as `hil metrics`
    state = s.streams["hil/local/plant/state"]      # topic -> {column -> numpy array}
    t, q4 = state["header.t"], state["q"][:, 3]     # (n,), (n,)  session time s, pendulum rad
    s.metadata["config"]["scenario"]["name"]        # the resolved config recorded in the file
    s.metadata["clock_offsets_ns"], s.truncated     # per-host offsets; True for a torn file
    df = s.frame("hil/local/controller/status")     # a pandas DataFrame, if pandas is installed

Attributes of the returned :class:`ReviewSession`:

- ``streams``: a read-only mapping topic -> columns, decoded on first access. Columns are
  numpy arrays ((n,) scalars, (n, k) vectors) or lists (strings, nested messages); nested
  fields are dotted ("header.t"); "log_time_ns", "publish_time_ns", "sequence" come from the
  MCAP records.
- ``metadata``: the ``hil.session`` record with ``config``, ``hosts`` and
  ``clock_offsets_ns`` parsed from JSON, plus ``mode``, ``schema_version``,
  ``package_version``, ``git_revision``.
- ``metrics``: :func:`hil.review.metrics.compute` of the session (scenario A/B/C metrics).
- ``series`` (:class:`hil.review.series.SessionSeries`), ``scenario``, ``config``, ``truncated``,
  ``figure_kinds`` (which of the paper's Figs. 8, 9-10, 11 apply), ``drops()``, ``events()``.

A file that is not a heave-hil session (no ``hil.session`` metadata) raises
:class:`ReviewError` naming the file; a torn file opens with ``truncated`` True and
everything readable in it.

To write the figures, .rrd files and HTML page of ``hil review`` from a script:
``hil.review.report.review(["a.mcap", "b.mcap"], out_dir="review", html=True)``.
"""
from hil.review.session import ReviewError, ReviewSession, Streams, open_session

__all__ = ["ReviewError", "ReviewSession", "Streams", "open_session"]
