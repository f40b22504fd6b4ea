"""Navigation to a goal view (paper IV-C, V-B): the mode and its phases, each in its own module.

* :mod:`~onboard.navigation.mode`: :class:`NavigationMode`, the phase machine of one tick;
* :mod:`~onboard.navigation.percept`: the seam between perception (what a frame tells the
  phase) and control (what the tick does with it);
* :mod:`~onboard.navigation.route`: the place localized at and the planned waypoints (computed
  by the perception job, not the control tick);
* :mod:`~onboard.navigation.target`: the desired views the servo drives to;
* :mod:`~onboard.navigation.sweep`: the camera sweep of recovery;
* :mod:`~onboard.navigation.motion`: the open-loop phases, turn in place and back off;
* :mod:`~onboard.navigation.outcome`: the phases and how a run ended.
"""

from onboard.navigation.mode import NavigationMode
from onboard.navigation.outcome import NavigationOutcome, Phase
from onboard.navigation.sweep import Sweep
from onboard.navigation.target import Target

__all__ = ["NavigationMode", "NavigationOutcome", "Phase", "Sweep", "Target"]
