"""Domain randomisation on MuJoCo's model fields (`config.DomainRandomisation`).

`ModelRandomiser` keeps the model's nominal values of every field a knob touches (cameras'
positions, orientations and fields of view, lights' positions and colours, the headlight, geom
colours, the task objects' masses and inertias, their geoms' friction) and, at each `apply`, puts
them back and draws afresh. Renderers read these fields at each frame (`mjv_updateScene`,
`mj_camlight`) and the physics at each step, so nothing is rebuilt.

The twin has no textures or materials (``model.ntex == model.nmat == 0``): "textures and colours"
is the geoms' colours here. What counts as a task object: the bodies whose geoms are in
`mjcf.OBJECT_GROUP` (every task's objects, e.g. PegTransfer's rings and pegboard).

Friction is one factor per episode on the geoms that grasp, carry and rest things (the task
objects', both tools' jaws and the box floor): MuJoCo gives a contact the larger of its two geoms'
friction (equal priorities, as here), so a factor per geom would be lost wherever the partner's is
larger (a jaw's 1.2 against a ring's 0.9: a ring's friction would never matter); one factor on both
scales every contact among them by exactly that factor. The port rims, the arms and the walls keep
theirs (the shaft in its port is the RCM's business).
"""

from __future__ import annotations

import mujoco
import numpy as np

from roboscope_gym.config import DomainRandomisation
from roboscope_gym.model.mjcf import OBJECT_GROUP

#: cameras that move as one (the endoscope and its fisheye source, the stereo pair): one draw each group
CAMERA_RIGS: tuple[tuple[str, ...], ...] = (("endoscope", "endoscope_wide"), ("stereo_left", "stereo_right"),
                                            ("overview",))
#: a lens's source camera whose field of view belongs to the lens (`cameras.FisheyeLens` sets its own)
_LENS_SOURCES = ("endoscope_wide",)


def _rotvec_quat(v: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, v / (np.linalg.norm(v) or 1.0), float(np.linalg.norm(v)))
    return q


class ModelRandomiser:
    """The nominal model fields and the draws about them; see the module docstring."""

    FIELDS = ("cam_pos", "cam_quat", "cam_fovy", "light_pos", "light_diffuse", "light_specular", "geom_rgba",
              "body_mass", "body_inertia", "geom_friction")

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.nominal = {f: getattr(model, f).copy() for f in self.FIELDS}
        hl = model.vis.headlight
        self._headlight = (np.array(hl.ambient), np.array(hl.diffuse), np.array(hl.specular))
        names = [model.camera(i).name for i in range(model.ncam)]
        self.rigs = [[names.index(c) for c in rig if c in names] for rig in CAMERA_RIGS]
        self.rigs = [r for r in self.rigs if r]
        self.pinholes = np.array([i for i, n in enumerate(names) if n not in _LENS_SOURCES], dtype=int)
        obj_geoms = np.flatnonzero(model.geom_group == OBJECT_GROUP)
        #: the task objects' geoms and bodies (the world body excluded)
        self.object_geoms = obj_geoms
        self.object_bodies = np.array(sorted({int(model.geom_bodyid[g]) for g in obj_geoms} - {0}), dtype=int)
        jaws = [g for g in range(model.ngeom)
                if model.body(int(model.geom_bodyid[g])).name.split("/")[-1] in ("jaw_a", "jaw_b")]
        floor = [model.geom("box/floor").id] if "box/floor" in {model.geom(g).name for g in range(model.ngeom)} else []
        #: the geoms whose friction the friction knob scales (see the module docstring)
        self.friction_geoms = np.array(sorted({*obj_geoms.tolist(), *jaws, *floor}), dtype=int)

    def restore(self) -> None:
        """Put every field back to its nominal value."""
        m = self.model
        for f, v in self.nominal.items():
            getattr(m, f)[:] = v
        hl = m.vis.headlight
        hl.ambient[:], hl.diffuse[:], hl.specular[:] = self._headlight

    def apply(self, dr: DomainRandomisation, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """Restore the nominal values, then draw every model knob of `dr` that is on from `rng`
        (one knob after another, in `DomainRandomisation.MODEL_KNOBS`' order). Returns what was
        drawn, by knob (for ``info["randomisation"]``)."""
        self.restore()
        m, nom, drawn = self.model, self.nominal, {}
        if dr.camera_pos or dr.camera_rot:
            offs = rng.uniform(-dr.camera_pos, dr.camera_pos, (len(self.rigs), 3))
            rots = rng.uniform(-dr.camera_rot, dr.camera_rot, (len(self.rigs), 3))
            for rig, off, rot in zip(self.rigs, offs, rots, strict=True):
                # cam_quat turns the camera's frame into its body's (the world here): turn it by `rot`, world axes
                dq = _rotvec_quat(rot)
                for c in rig:
                    m.cam_pos[c] = nom["cam_pos"][c] + off
                    mujoco.mju_mulQuat(m.cam_quat[c], dq, nom["cam_quat"][c])
            drawn["camera_pos"], drawn["camera_rot"] = offs, rots
        if dr.camera_fovy:
            d = rng.uniform(-dr.camera_fovy, dr.camera_fovy, len(self.pinholes))
            m.cam_fovy[self.pinholes] = nom["cam_fovy"][self.pinholes] + d
            drawn["camera_fovy"] = d
        if dr.light_pos:
            d = rng.uniform(-dr.light_pos, dr.light_pos, (m.nlight, 3))
            m.light_pos[:] = nom["light_pos"] + d
            drawn["light_pos"] = d
        if dr.light_intensity:
            k = rng.uniform(1 - dr.light_intensity, 1 + dr.light_intensity, m.nlight + 1)
            m.light_diffuse[:] = nom["light_diffuse"] * k[:-1, None]
            m.light_specular[:] = nom["light_specular"] * k[:-1, None]
            hl = m.vis.headlight
            amb, dif, spe = self._headlight
            hl.ambient[:], hl.diffuse[:], hl.specular[:] = amb * k[-1], dif * k[-1], spe * k[-1]
            drawn["light_intensity"] = k
        if dr.colour:
            d = rng.uniform(-dr.colour, dr.colour, (m.ngeom, 3))
            m.geom_rgba[:, :3] = np.clip(nom["geom_rgba"][:, :3] + d, 0.0, 1.0)
            drawn["colour"] = d
        if dr.mass and len(self.object_bodies):
            k = rng.uniform(1 - dr.mass, 1 + dr.mass, len(self.object_bodies))
            b = self.object_bodies
            m.body_mass[b] = nom["body_mass"][b] * k
            m.body_inertia[b] = nom["body_inertia"][b] * k[:, None]
            drawn["mass"] = k
        if dr.friction and len(self.friction_geoms):
            k = rng.uniform(1 - dr.friction, 1 + dr.friction, 1)
            g = self.friction_geoms
            m.geom_friction[g] = nom["geom_friction"][g] * k
            drawn["friction"] = k
        return drawn
