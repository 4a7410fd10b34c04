"""pendulab: from equations to verified controllers for underactuated pendulum mechanisms."""

from pendulab.version import __version__
