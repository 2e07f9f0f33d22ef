"""Draw a clip's codec noise again: the same frames encoded with another libx264 thread count
give other valid bytes (docs/architecture.md "Codecs", docs/hinge.md "Fragile to the codec")."""

from __future__ import annotations

from nodes import video

_INIT = video.VideoWriter.__init__  # the writer's own, so repeated calls do not stack


def encoder_threads(threads: int, setattr=setattr) -> None:
    """Make every nodes.video VideoWriter encode with ``threads`` libx264 threads. ``setattr``:
    pytest's ``monkeypatch.setattr`` to undo it after a test; the builtin for good."""

    def init(self, *args, **kwargs) -> None:
        _INIT(self, *args, **kwargs)
        self._stream.thread_count = threads

    setattr(video.VideoWriter, "__init__", init)
