"""Struct-of-arrays traffic state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .sim.kernels import velocity


@dataclass
class TrafficState:
    """The traffic at one instant; one array per field, index = aircraft slot.

    Attributes:
        pos: (N, 3) positions x, y, z (length units).
        heading: (N,) heading phi, rad, wrapped to [-pi, pi).
        u: (N,) horizontal speed applied over the last step (length/time; negative = reverse).
        w: (N,) vertical speed applied over the last step (length/time).
        omega: (N,) turn rate applied over the last step (rad/time).
        active: (N,) bool, aircraft still flying (not arrived, collided or out).
        goal: (N, 3) destinations. goal_heading: (N,) desired final headings, rad.
        time: simulated time since reset (time units).
        picture_pos, picture_vel: (N, 3) the broadcast picture of every slot (what the others
            know of it, :mod:`nfair_env.surveillance`), or None under perfect surveillance.
    """

    pos: np.ndarray
    heading: np.ndarray
    u: np.ndarray
    w: np.ndarray
    omega: np.ndarray
    active: np.ndarray
    goal: np.ndarray
    goal_heading: np.ndarray
    time: float = 0.0

    # the broadcast picture: plain attributes, not dataclass fields (see sim.state.Traffic)
    picture_pos = None
    picture_vel = None
    #: (N,) int env steps since each slot's aircraft entered (timed traffic: 0 on the step a
    #: new flight took the slot), or None (every aircraft flies from the reset)
    age = None

    def with_picture(self, picture_pos: np.ndarray | None, picture_vel: np.ndarray | None) -> "TrafficState":
        """Set the picture (N, 3) on this record; returns it."""
        self.picture_pos, self.picture_vel = picture_pos, picture_vel
        return self

    @property
    def n(self) -> int:
        return int(self.pos.shape[0])

    @property
    def vel(self) -> np.ndarray:
        """(N, 3) current velocity [u cos(phi), u sin(phi), w] (length/time)."""
        return velocity(self.u, self.heading, self.w)

    def copy(self) -> "TrafficState":
        return TrafficState(
            pos=self.pos.copy(), heading=self.heading.copy(), u=self.u.copy(), w=self.w.copy(),
            omega=self.omega.copy(), active=self.active.copy(), goal=self.goal.copy(),
            goal_heading=self.goal_heading.copy(), time=self.time,
        ).with_picture(None if self.picture_pos is None else self.picture_pos.copy(),
                       None if self.picture_vel is None else self.picture_vel.copy()).with_age(
            None if self.age is None else self.age.copy())

    def with_age(self, age: np.ndarray | None) -> "TrafficState":
        """Set the per-slot ages (N,) on this record; returns it."""
        self.age = age
        return self

    def read_only(self) -> "TrafficState":
        """A copy whose arrays cannot be written (what ``env.traffic`` hands out)."""
        c = self.copy()
        for a in (c.pos, c.heading, c.u, c.w, c.omega, c.active, c.goal, c.goal_heading, c.picture_pos,
                  c.picture_vel, c.age):
            if a is not None:
                a.setflags(write=False)
        return c
