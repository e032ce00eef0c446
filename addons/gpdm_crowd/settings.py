# SPDX-License-Identifier: MIT
"""The add-on's settings: the gpdm path (an add-on preference) and the per-scene run
settings and state (Scene.gpdm_crowd). Defaults follow `gpdm learn --help` and
`gpdm crowd --help` (gpdm 0.1.0); frames 0 and subsample 0 leave the choice to gpdm / the
clip."""

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty,
                       StringProperty)

from . import runner


class GpdmCrowdPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    gpdm_path: StringProperty(
        name="gpdm executable", subtype='FILE_PATH', default="",
        description="Path to the gpdm program; empty: $GPDM_BIN, else gpdm on PATH")

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "gpdm_path")
        path, err = runner.find_gpdm(bpy.path.abspath(self.gpdm_path) if self.gpdm_path else "")
        row = layout.row()
        row.label(text=("uses: " + path) if path else err, icon='NONE' if path else 'ERROR')
        row.operator("gpdm.check_gpdm", text="Check")


def preferences(context=None):
    ctx = context or bpy.context
    return ctx.preferences.addons[__package__].preferences


SOURCES = [
    ('BVH', "BVH file", "Learn from a BVH file on disk"),
    ('ACTION', "Active armature", "Learn from the active armature's action (its own frame "
               "range, exported with Blender's BVH exporter)"),
    ('MODEL', "Learned model", "Skip learning: sample from a .gpdm model file"),
]

LAYOUTS = [
    ('grid', "Grid", "A marching block"),
    ('line', "Line", "One rank"),
    ('random', "Random", "Scattered"),
    ('circle', "Circle", "A ring walking round"),
]

BACKENDS = [
    ('ref', "CPU (reference)", "Scalar C code"),
    ('cl', "OpenCL", "The OpenCL device (GPDM_DEVICE, else the first GPU, else PoCL's CPU)"),
]


class GpdmCrowdSettings(bpy.types.PropertyGroup):
    source: EnumProperty(name="Source", items=SOURCES, default='BVH')
    # No FILE_PATH subtype: the panel's own browse button (gpdm.pick_bvh) shows .bvh files only.
    bvh_path: StringProperty(name="BVH", default="",
                             description="Motion clip to learn from (.bvh; // is the .blend's folder)")
    model_path: StringProperty(name="Model", subtype='FILE_PATH', default="",
                               description="A model written by 'gpdm learn' (.gpdm)")

    agents: IntProperty(name="Agents", default=16, min=1, soft_max=200,
                        description="Number of agents (gpdm crowd -n)")
    frames: IntProperty(name="Frames", default=0, min=0, soft_max=2000,
                        description="Frames of the crowd (-T); 0: gpdm's choice, 2 s of a "
                                    "cyclic clip (a walk) or the whole of any other clip")
    variety: FloatProperty(name="Variety", default=0.25, min=0.0, soft_max=1.0,
                           description="How differently the agents move (--variety; 0: the "
                                       "model's own posterior)")
    layout: EnumProperty(name="Layout", items=LAYOUTS, default='grid',
                         description="How the agents stand on the floor (--layout)")
    spacing: FloatProperty(name="Spacing", default=1.5, min=0.05, soft_max=10.0, unit='LENGTH',
                           description="Distance between neighbours in metres (--spacing)")
    phase_jitter: BoolProperty(name="Phase jitter", default=False,
                               description="Random start-time offsets, so the crowd is not "
                                           "in lock-step (--phase-jitter)")
    seed: IntProperty(name="Seed", default=1, min=0,
                      description="Random seed of sampling and placement (--seed)")

    learn_iters: IntProperty(name="Learning iterations", default=1000, min=1, soft_max=5000,
                             description="Iteration cap of 'gpdm learn' (--iters); it stops "
                                         "sooner when converged")
    subsample: IntProperty(name="Subsample", default=0, min=0, soft_max=16,
                           description="Learn from every k-th frame (--subsample); 0: about "
                                       "60 fps from the clip's rate")
    reuse_model: BoolProperty(name="Reuse learned model", default=True,
                              description="Skip learning when the same clip was learned with "
                                          "the same settings before (models/ in the output folder)")
    warmup: IntProperty(name="HMC warm-up", default=20, min=0, soft_max=1000,
                        description="HMC warm-up iterations of the pooled pilot chains "
                                    "(gpdm crowd --warmup)")
    hmc_iters: IntProperty(name="HMC iterations", default=3, min=1, soft_max=1000,
                           description="HMC sampling iterations per agent (gpdm crowd --iters)")
    pool: IntProperty(name="Pilot chains", default=-1, min=-1, soft_max=64,
                      description="Pooled warm-up: pilot chains whose step size, mass matrix "
                                  "and draws every agent starts from (gpdm crowd --pool; "
                                  "-1: gpdm's default, max(8, agents / 8); 0: every agent "
                                  "warms up alone)")
    backend: EnumProperty(name="Backend", items=BACKENDS, default='ref',
                          description="Where learning and sampling compute (--backend)")
    previews: BoolProperty(name="Previews and report", default=False,
                           description="Also write gpdm's previews, videos and index.html "
                                       "(slower; off: --no-previews)")
    extrapolate: BoolProperty(name="Extrapolate", default=False,
                              description="Allow more frames than a clip that is not cyclic "
                                          "has (--extrapolate)")
    output_dir: StringProperty(name="Output folder", subtype='DIR_PATH', default="",
                               description="Where runs are written; empty: gpdm_crowd/ beside "
                                           "the saved .blend file, else the system's temp folder")
    learn_extra: StringProperty(name="Extra learn flags", default="",
                                description="More 'gpdm learn' flags, as on a command line")
    crowd_extra: StringProperty(name="Extra crowd flags", default="",
                                description="More 'gpdm crowd' flags, as on a command line")

    # State of the current or last run (written by the operator, shown by the panel).
    progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=100.0,
                            subtype='PERCENTAGE', precision=0)
    status: StringProperty(name="Status", default="")
    last_run_dir: StringProperty(name="Last run", subtype='DIR_PATH', default="")


classes = (GpdmCrowdPreferences, GpdmCrowdSettings)
