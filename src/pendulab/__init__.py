"""pendulab: from equations to verified controllers for underactuated pendulum mechanisms."""

__version__ = "0.1.0"
