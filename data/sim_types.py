"""The cable simulator's parameters and the record of one action (``data.sim.CableSim``)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SimParams:
    """Physical and numerical parameters of :class:`CableSim` (units: mm, s, mass units).

    Attributes:
        dt_s: time step; the cable's chain is stiff, so keep it at 1-2 ms.
        iterations: pymunk solver iterations per step.
        cable_radius_mm: half the cable's thickness.
        segment_mass: mass of one segment (the unit is arbitrary: forces scale with it).
        friction_coeff, gravity_mm_s2: table friction force per segment is their product
            times ``segment_mass``.
        bend_stiffness: rotary spring stiffness between neighbouring segments, as a fraction
            of the friction torque that holds one joint still per radian; below about 0.6
            the cable keeps the shape it is laid in, as a real cable with some memory does.
        bend_damping: rotary damping, in units of the critical damping of one joint.
        lifted_friction: friction of the lifted (grasped) segments relative to the table's.
        carry_speed_mm_s: the gripper's speed along the straight carry line.
        grip_force: the gripper's maximum force, in units of the whole cable's friction: high,
            as a position-controlled arm's, so the grasped point reaches the place point and
            drags the cable (which slides around the frictionless components) after it.
        hold_force: the extra grippers' maximum force, same units; a hold whose pin works at
            this limit for ``release_steps`` steps in a row is let go (the held points make
            the move infeasible: the cable between a hold and the gripper is taut).
        release_steps: see ``hold_force``.
        settle_speed_mm_s: settled when no segment moves faster than this.
        settle_max_steps: step cap of one settle.
        wall_radius_mm: half-thickness of a tunnel's walls.
    """

    dt_s: float = 0.002
    iterations: int = 12
    cable_radius_mm: float = 2.5
    segment_mass: float = 1.0
    friction_coeff: float = 0.5
    gravity_mm_s2: float = 9810.0
    bend_stiffness: float = 0.3
    bend_damping: float = 0.5
    lifted_friction: float = 0.1
    carry_speed_mm_s: float = 400.0
    grip_force: float = 40.0
    hold_force: float = 3.0
    release_steps: int = 5
    settle_speed_mm_s: float = 2.0
    settle_max_steps: int = 600
    wall_radius_mm: float = 1.0


@dataclass(frozen=True)
class ActionRecord:
    """What one :meth:`CableSim.pick_place` did.

    Attributes:
        steps: physics steps simulated.
        wall_ms: wall-clock time, ms.
        settled: whether the cable came to rest before the step cap.
        segment: index of the grasped segment.
        place_error_mm: distance between the grasped cable point and the place point when
            the gripper let go (large when the cable snagged and the gripper could not pull).
        resolved: number of lifted segments pushed out of a component when lowered.
        released: number of holds let go during the carry because they made it infeasible.
    """

    steps: int
    wall_ms: float
    settled: bool
    segment: int
    place_error_mm: float
    resolved: int
    released: int = 0
