"""TEMPORARY (branch ``viz`` only, deleted in its last commit): the names that app/, cli/ and sweep/ still
import from here, until the integrator points them at their new modules (see the branch's report)."""

from trident_cli.viz.atlas import write_atlas_recording
from trident_cli.viz.live import LIVE_EMIT_S, LiveRecording
from trident_cli.viz.live_atlas import LiveAtlas
from trident_cli.viz.rrd import write_recording
from trident_cli.viz.trace import RecordingData
from trident_cli.viz.viewer import DEFAULT_URL, LiveError, abandoned, printable

__all__ = [
    "DEFAULT_URL",
    "LIVE_EMIT_S",
    "LiveAtlas",
    "LiveError",
    "LiveRecording",
    "RecordingData",
    "abandoned",
    "printable",
    "write_atlas_recording",
    "write_recording",
]
