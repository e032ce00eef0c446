/* viz: everything an animator looks at, drawn with cairo from plain data - cameras that
 * project world points to pixels, stick figures and filmstrips, line and latent-space
 * plots, crowd stills, MP4 animations (raw frames piped to ffmpeg) and the HTML report of a
 * run folder. Owner: viz (files viz.h, viz_*.c).
 *
 * WORLD. y is up, the floor is the x-z plane (the mocap_skel convention). Positions are in
 * the skeleton's file units; a track carries unit_m (metres per unit, 0 when unknown, e.g.
 * BVH) so grids and labels can be in metres.
 *
 * OUTPUT. Every writer picks the format from the path's extension (.png, .svg; .mp4 for the
 * animations) and writes atomically (gpdm_afile or a temp name + rename): on failure
 * nothing is left at the path. Writers return gpdm_status codes and fill err (may be NULL).
 *
 * COLOURS. One fixed qualitative palette (Tableau 10), indexed by chain / motion number, so a
 * chain has the same colour in every picture of a run. GPDM_VIZ_COLOR_TRAIN is the dark
 * neutral used for the training clip; GPDM_VIZ_COLOR_AUTO means "this item's position in
 * the list".
 *
 * LAYOUTS. Latent trajectories are column-major like gpdm_model's X: n x q, X[i + d*ld]
 * (frame i, latent dimension d), ld >= n. Per-chain series (warm-up, sigma^2) are
 * chain-major: v[c*n + i] is chain c at step i.
 *
 * OWNERSHIP. gpdm_viz_track owns its arrays (gpdm_viz_track_free, idempotent, accepts a
 * zeroed struct). Every other input is borrowed for the duration of the call. */
#ifndef GPDM_VIZ_H
#define GPDM_VIZ_H

#include <cairo.h>
#include <stddef.h>
#include <sys/types.h>

#include "core/gpdm_io.h"
#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

/* ---- colours -------------------------------------------------------------------------- */
typedef struct gpdm_viz_rgb {
    double r, g, b; /* 0..1 */
} gpdm_viz_rgb;

#define GPDM_VIZ_COLOR_TRAIN (-1)
#define GPDM_VIZ_COLOR_AUTO (-2)
#define GPDM_VIZ_PALETTE_SIZE 10

/* Palette colour i (cycles for i >= 10); GPDM_VIZ_COLOR_TRAIN gives the training colour. */
gpdm_viz_rgb gpdm_viz_palette(int i);
/* Colour index to use for item `pos` of a list whose colour field is `color`. */
int gpdm_viz_color_index(int color, int pos);
/* Background of every picture (light warm grey) and the darker shade joint dots use. */
gpdm_viz_rgb gpdm_viz_background(void);
gpdm_viz_rgb gpdm_viz_joint_color(gpdm_viz_rgb bone);
/* Linear mix: t = 0 gives a, 1 gives b. */
gpdm_viz_rgb gpdm_viz_mix(gpdm_viz_rgb a, gpdm_viz_rgb b, double t);

/* ---- output files --------------------------------------------------------------------- */
typedef enum gpdm_viz_format {
    GPDM_VIZ_FMT_UNKNOWN = 0, GPDM_VIZ_FMT_PNG, GPDM_VIZ_FMT_SVG, GPDM_VIZ_FMT_MP4
} gpdm_viz_format;
gpdm_viz_format gpdm_viz_format_of(const char *path); /* by extension, case-insensitive */

/* A drawing target for one still picture: PNG (ARGB image surface, saved at commit) or SVG
 * (streamed into the temp file). open paints the background; draw with c->cr; commit
 * writes and renames into place; abort removes everything. Both are safe on a zeroed or
 * already closed canvas. */
typedef struct gpdm_viz_canvas {
    cairo_surface_t *surf;
    cairo_t *cr;
    gpdm_viz_format fmt;
    int width, height;
    gpdm_afile af;
} gpdm_viz_canvas;
int gpdm_viz_canvas_open(gpdm_viz_canvas *c, const char *path, int width, int height,
                         gpdm_err *err);
int gpdm_viz_canvas_commit(gpdm_viz_canvas *c, gpdm_err *err);
void gpdm_viz_canvas_abort(gpdm_viz_canvas *c);

/* Text helpers (cairo toy API, "sans-serif"). align: 0 left, 0.5 centre, 1 right of x;
 * y is the baseline. */
void gpdm_viz_text(cairo_t *cr, double x, double y, double size, int bold, double align,
                   gpdm_viz_rgb col, const char *s);
/* Advance width in px of s at that size (measured on a scratch surface). */
double gpdm_viz_text_width(double size, int bold, const char *s);

/* ---- camera --------------------------------------------------------------------------- */
typedef enum gpdm_viz_view {
    GPDM_VIEW_SIDE = 0,      /* from the walker's right (-x for travel +z): travel goes right */
    GPDM_VIEW_FRONT,         /* facing the walker */
    GPDM_VIEW_TOP,           /* from above: travel goes right, the walker's left is up */
    GPDM_VIEW_THREE_QUARTER  /* front-right, 40 deg round from the side, 25 deg up */
} gpdm_viz_view;

/* "side", "front", "top", "three-quarter" (also "3q"). Returns 1 if known. */
int gpdm_viz_view_parse(const char *s, gpdm_viz_view *out);
const char *gpdm_viz_view_name(gpdm_viz_view v);

/* Camera basis: u right, v up on screen, w towards the viewer (u x v = w). A point p maps
 * to (a, b, c) = (u, v, w) . (p - target); orthographic (dist == 0): pixel
 * (cx + scale*a, cy - scale*b); perspective (dist > 0, eye at target + dist*w):
 * f = dist / (dist - c), pixel (cx + scale*f*a, cy - scale*f*b). */
typedef struct gpdm_viz_camera {
    gpdm_viz_view view;
    double u[3], v[3], w[3];
    double target[3];
    double dist;        /* 0: orthographic */
    double scale;       /* pixels per world unit (at the target's depth) */
    double cx, cy;      /* pixel of the target */
    int width, height;  /* picture size the camera was framed for */
} gpdm_viz_camera;

/* Basis for a view; yaw_deg turns the camera about y so that "travel direction" is
 * (sin yaw, 0, cos yaw) instead of +z. perspective applies only to three-quarter (others
 * are always orthographic). Target at the origin, scale 1, centred in width x height. */
void gpdm_viz_camera_init(gpdm_viz_camera *cam, gpdm_viz_view view, double yaw_deg,
                          int perspective, int width, int height);
/* Yaw (degrees) of the floor direction from the first to the last of n points
 * (xyz, stride 3*stride_pts doubles); 0 when they travel less than min_travel. */
double gpdm_viz_travel_yaw(const double *pts, int n, int stride_pts, double min_travel);
/* Auto-framing: sets target (centre of the points' bounding box), the perspective distance
 * (3 x the box diagonal) and scale/cx/cy so that every point lands inside the rectangle
 * (x0, y0, w, h) in pixels, with `margin` pixels to spare. Non-finite points are skipped.
 * Returns GPDM_ERR_INVALID if there is no finite point or the rectangle is empty. */
int gpdm_viz_camera_fit(gpdm_viz_camera *cam, const double *pts, size_t npts, double x0,
                        double y0, double w, double h, double margin);
/* Projects p; returns 0 if it is behind a perspective camera (pixel left unset). depth
 * (may be NULL) grows away from the viewer. */
int gpdm_viz_camera_project(const gpdm_viz_camera *cam, const double p[3], double *px,
                            double *py, double *depth);

/* ---- tracks: world joint positions of one motion -------------------------------------- */
typedef struct gpdm_viz_track {
    int njoints, nframes;
    int *parent;        /* njoints, -1 for the root (owned) */
    signed char *side;  /* njoints: -1 left limb, +1 right limb, 0 centre (owned) */
    double *pos;        /* nframes * njoints * 3: pos[(f*njoints + j)*3 + k] (owned) */
    int head_a, head_b; /* head drawn at the midpoint of these joints (-1: none) */
    double fps;         /* frames per second (0: unknown) */
    double unit_m;      /* metres per unit (0: unknown) */
    int color;          /* palette index, GPDM_VIZ_COLOR_TRAIN or GPDM_VIZ_COLOR_AUTO */
    char label[64];     /* shown in legends and row titles ("" = none) */
} gpdm_viz_track;

/* Allocates arrays for njoints x nframes (pos zeroed, side 0, head -1, color AUTO) and copies
 * parent (parent[j] < j, -1 for roots). */
int gpdm_viz_track_alloc(gpdm_viz_track *t, int njoints, int nframes, const int *parent,
                         gpdm_err *err);
/* Forward kinematics of every frame of m on s (gpdm_skel_fk) into a new track; finds the head
 * (joint "head"/"Head" and its end site) and left/right limbs by name (lNAME/rNAME in ASF,
 * LeftNAME/RightNAME in BVH). fps from m->frame_time, unit_m from the ASF length unit. */
int gpdm_viz_track_fk(gpdm_viz_track *t, const gpdm_skel *s, const gpdm_motion *m,
                      gpdm_err *err);
void gpdm_viz_track_free(gpdm_viz_track *t);
/* Rigid placement on the floor: rotate every frame by yaw_deg about the vertical axis
 * through the first frame's root, then move by (dx, dz). */
void gpdm_viz_track_place(gpdm_viz_track *t, double yaw_deg, double dx, double dz);
static inline const double *gpdm_viz_track_joint(const gpdm_viz_track *t, int f, int j)
{
    return t->pos + ((size_t)f * (size_t)t->njoints + (size_t)j) * 3;
}

/* ---- stick figures -------------------------------------------------------------------- */
typedef struct gpdm_viz_stick_style {
    double line_w;   /* bone width, px (default 2.5) */
    double joint_r;  /* joint dot radius, px (default 2.5; 0: no dots) */
    double head_r;   /* head radius, px; 0: from the head bone's projected length (min 5) */
    double alpha;    /* 1 opaque */
} gpdm_viz_stick_style;
void gpdm_viz_stick_style_init(gpdm_viz_stick_style *st);

/* Draws frame f of t: bones (joint to parent) as round-capped lines in col (left limbs a
 * lighter tint of it), far bones first; joints where bones meet (not end sites) as dots in
 * gpdm_viz_joint_color(col); the head as a larger filled circle. offset (may be NULL) is added to every position. */
void gpdm_viz_stick_draw(cairo_t *cr, const gpdm_viz_camera *cam, const gpdm_viz_track *t,
                         int f, const double offset[3], gpdm_viz_rgb col,
                         const gpdm_viz_stick_style *st);

/* Ground under a view: for side/front, a floor line with a light band below and a tick
 * every `spacing` units between xmin..xmax along the screen; for top/three-quarter a grid
 * over the floor box [x0,x1] x [z0,z1] with lines every `spacing` units. */
void gpdm_viz_ground_draw(cairo_t *cr, const gpdm_viz_camera *cam, double x0, double x1,
                          double z0, double z1, double spacing);
/* Grid spacing in file units: 1 m when unit_m is known, else a fifth of extent (rounded
 * to a 1-2-5 number). */
double gpdm_viz_grid_spacing(double unit_m, double extent);

typedef struct gpdm_viz_strip_opts {
    int every;          /* draw every k-th frame (default 10) */
    int height;         /* height of one row in px (default 300) */
    int width;          /* 0: by frame count / path length */
    int centred;        /* 1: each frame in its own cell, root over the cell centre;
                         * 0 (default): the figure advances along its path */
    int overlay;        /* several tracks: 1 all in one row, 0 (default) one row each */
    gpdm_viz_view view; /* default side */
    int perspective;    /* three-quarter only */
    double yaw_deg;     /* NAN (default): from the first track's root travel */
    const char *title;  /* NULL: none */
    int frame_labels;   /* 1 (default): time or frame number under each cell (centred) */
} gpdm_viz_strip_opts;
void gpdm_viz_strip_opts_init(gpdm_viz_strip_opts *o);

/* Filmstrip of one or more tracks (PNG or SVG by extension). Several tracks share one
 * scale, one row each (labelled) or overlaid in their colours. */
int gpdm_viz_filmstrip_write(const char *path, const gpdm_viz_track *tracks, int ntracks,
                             const gpdm_viz_strip_opts *o, gpdm_err *err);

/* ---- line plots ----------------------------------------------------------------------- */
typedef struct gpdm_viz_rect {
    double x, y, w, h;
} gpdm_viz_rect;

typedef struct gpdm_viz_series {
    const double *x;    /* NULL: x = x0 + i * dx */
    const double *y;    /* n values; non-finite values break the line */
    int n;
    double x0, dx;      /* used when x is NULL (dx 0 means 1) */
    const char *label;  /* NULL: not in the legend */
    int color;          /* palette index / TRAIN / AUTO */
    int dashed;
    int points;         /* 1: dots at the samples too */
    double width;       /* line width px (0: 2) */
    const double *lo, *hi; /* both non-NULL: a shaded band from lo[i] to hi[i] under the line
                              (same x as y; non-finite values break it) */
} gpdm_viz_series;

typedef struct gpdm_viz_plot_opts {
    const char *title, *xlabel, *ylabel;
    int width, height;     /* default 640 x 400 */
    int logy;              /* 1 log10 y axis (non-positive values skipped) */
    double xmin, xmax, ymin, ymax; /* NAN: automatic */
    double hline;          /* NAN: none; else a dashed reference line at y = hline */
    const char *hline_label;
    int legend;            /* 1 (default) */
} gpdm_viz_plot_opts;
void gpdm_viz_plot_opts_init(gpdm_viz_plot_opts *o);

/* Draws a plot into the rectangle r of an existing cairo context (title, axes with ticks,
 * grid, labels, legend inside the data area). *area (may be NULL) receives the data area. */
void gpdm_viz_plot_draw(cairo_t *cr, gpdm_viz_rect r, const gpdm_viz_plot_opts *o,
                        const gpdm_viz_series *s, int ns, gpdm_viz_rect *area /* OUT */);
int gpdm_viz_plot_write(const char *path, const gpdm_viz_plot_opts *o,
                        const gpdm_viz_series *s, int ns, gpdm_err *err);

/* Learning curve: objective f[i] per iteration i (0..n-1). */
int gpdm_viz_plot_learning_curve(const char *path, const double *f, int n, const char *title,
                                 gpdm_err *err);
/* The whole learning curve of a model (gpdm_model.h LEARNING CURVE), GPDM_VIZ_LEARNING_W x
 * GPDM_VIZ_LEARNING_H: the objective L per iteration (top), L - min L on a log axis (middle:
 * the late progress the top panel flattens; the minimum itself is not drawn), and the
 * reconstruction RMS in degrees (bottom; values < 0 mean unknown and are skipped; without
 * rms the panel is left out and the picture is 2/3 as high). iter NULL: 0, 1, ...;
 * rms may be NULL. */
#define GPDM_VIZ_LEARNING_W 760
#define GPDM_VIZ_LEARNING_H 840
typedef struct gpdm_viz_learning {
    const double *iter, *f, *rms; /* n values each (iter, rms may be NULL) */
    int n;
    int stride;                   /* distance between consecutive values (0: 1), so the
                                   * row-major model curve can be passed as it is */
} gpdm_viz_learning;
int gpdm_viz_plot_learning(const char *path, const gpdm_viz_learning *lc, const char *title,
                           gpdm_err *err);
/* HMC warm-up: acceptance rate (top, 0..1, dashed target line when target is finite) and
 * step size (bottom, log axis) for nchains chains over n warm-up iterations, chain-major. */
int gpdm_viz_plot_warmup(const char *path, const double *accept, const double *step, int n,
                         int nchains, double target, gpdm_err *err);
/* Per-frame confidence sigma^2 over time, nchains chains of nframes, chain-major; x in
 * seconds when fps > 0, else frames. Log axis when the values span over 100x. */
int gpdm_viz_plot_sigma2(const char *path, const double *s2, int nframes, int nchains,
                         double fps, gpdm_err *err);

/* ---- latent space --------------------------------------------------------------------- */
typedef struct gpdm_viz_traj {
    const double *X;    /* n x q column-major, X[i + d*ld] */
    int n, q, ld;       /* ld 0 means n */
    const int *starts;  /* NULL, or nseq + 1 sequence starts (gpdm_model convention) */
    int nseq;
    const char *label;
    int color;          /* palette index / TRAIN / AUTO */
    int points;         /* 1: dots at every frame */
    int dashed;
} gpdm_viz_traj;

typedef struct gpdm_viz_latent_panel {
    const char *title;
    const gpdm_viz_traj *tr;
    int ntr;
    int dims3;          /* 0: dimensions 1-2 in a plane; 1: dimensions 1-3 in 3-D */
} gpdm_viz_latent_panel;

/* Panels laid out in a grid of `cols` columns (0: all in one row), each panel_w x panel_h
 * px (0: 420 x 380). area (may be NULL) receives npanels data areas. Equal axis scales. */
int gpdm_viz_latent_write(const char *path, const char *title,
                          const gpdm_viz_latent_panel *panels, int npanels, int cols,
                          int panel_w, int panel_h, gpdm_viz_rect *area /* OUT */,
                          gpdm_err *err);
/* Figure-2 style: PCA initialisation vs learned trajectory, 2-D (and 3-D when q >= 3). */
int gpdm_viz_plot_latent_compare(const char *path, const char *title,
                                 const gpdm_viz_traj *init, const gpdm_viz_traj *learned,
                                 gpdm_err *err);
/* Figure-3 style: sampled trajectories (coloured per chain) over the training trajectory,
 * 2-D (and 3-D when q >= 3). */
int gpdm_viz_plot_latent_samples(const char *path, const char *title,
                                 const gpdm_viz_traj *train, const gpdm_viz_traj *samples,
                                 int nsamples, gpdm_err *err);

/* ---- crowds --------------------------------------------------------------------------- */
typedef struct gpdm_viz_crowd_opts {
    int width, height;  /* default 960 x 640 */
    gpdm_viz_view view; /* GPDM_VIEW_TOP or GPDM_VIEW_THREE_QUARTER (default) */
    int perspective;    /* three-quarter: 1 (default) */
    int frame;          /* frame to show (clamped per track); -1 (default): each track's last */
    int trails;         /* 1 (default): root path on the floor up to the shown frame */
    double grid;        /* grid spacing in units; 0: 1 m (gpdm_viz_grid_spacing) */
    const char *title;
} gpdm_viz_crowd_opts;
void gpdm_viz_crowd_opts_init(gpdm_viz_crowd_opts *o);
/* Frames a camera on every joint of every frame of the tracks (for stills and videos). */
int gpdm_viz_crowd_camera(gpdm_viz_camera *cam, const gpdm_viz_track *tracks, int n,
                          const gpdm_viz_crowd_opts *o, gpdm_err *err);
/* Draws the crowd at `frame` (see opts) with a camera from gpdm_viz_crowd_camera. */
void gpdm_viz_crowd_draw(cairo_t *cr, const gpdm_viz_camera *cam,
                         const gpdm_viz_track *tracks, int n, int frame,
                         const gpdm_viz_crowd_opts *o);
int gpdm_viz_crowd_write(const char *path, const gpdm_viz_track *tracks, int n,
                         const gpdm_viz_crowd_opts *o, gpdm_err *err);

/* ---- animations (ffmpeg) -------------------------------------------------------------- */
/* Finds ffmpeg: $GPDM_FFMPEG, else "ffmpeg" on PATH, else /usr/bin/ffmpeg. Writes its path
 * into buf; returns 1 if found (executable). */
int gpdm_viz_ffmpeg_find(char *buf, size_t bufsz);

/* A video being written: BGRA frames piped into ffmpeg, which writes "PATH.tmp.PID.mp4";
 * close waits for it, checks its exit status and renames into place. Codec: libx264
 * (yuv420p) when this ffmpeg has it, else mpeg4. width and height must be even. SIGPIPE is
 * blocked in the calling thread while frames are written (and restored). */
typedef struct gpdm_viz_video {
    pid_t pid;          /* 0: not running */
    int fd;             /* ffmpeg's stdin, -1 when closed */
    int width, height;
    int nframes;
    char path[4096], tmp[4096], log[4096];
} gpdm_viz_video;
/* GPDM_ERR_UNSUPPORTED ("ffmpeg not found ...") when there is no ffmpeg. */
int gpdm_viz_video_open(gpdm_viz_video *v, const char *path, int width, int height,
                        double fps, gpdm_err *err);
/* img: an image surface of width x height (ARGB32 or RGB24). */
int gpdm_viz_video_frame(gpdm_viz_video *v, cairo_surface_t *img, gpdm_err *err);
int gpdm_viz_video_close(gpdm_viz_video *v, gpdm_err *err);
void gpdm_viz_video_abort(gpdm_viz_video *v);

typedef struct gpdm_viz_anim_opts {
    int width, height;  /* whole video (rounded up to even); default 640 x 360 per panel */
    double fps;         /* video frame rate (default 30) */
    int every;          /* 0 (default): sample the motion at the video rate (real time);
                         * k > 0: every k-th motion frame, one per video frame */
    gpdm_viz_view view; /* single/side by side: default side; crowd: three-quarter */
    int perspective;
    double yaw_deg;     /* NAN: from the first track's travel */
    const char *title;
    int max_frames;     /* 0: no cap */
} gpdm_viz_anim_opts;
void gpdm_viz_anim_opts_init(gpdm_viz_anim_opts *o);
/* One motion, or several side by side (one panel each, shared scale, labels). */
int gpdm_viz_anim_motions(const char *path, const gpdm_viz_track *tracks, int n,
                          const gpdm_viz_anim_opts *o, gpdm_err *err);
/* A crowd (tracks already placed in world space) from a fixed three-quarter or top camera. */
int gpdm_viz_anim_crowd(const char *path, const gpdm_viz_track *tracks, int n,
                        const gpdm_viz_anim_opts *o, gpdm_err *err);

/* ---- report --------------------------------------------------------------------------- */
/* Writes an HTML page (out_path; NULL: RUN_DIR/index.html) gathering the pictures (PNG,
 * SVG, MP4) of run_dir and its subfolders (two levels: a demo folder's crowd/previews/),
 * the key numbers of each JSON file
 * (top-level and second-level scalars) with the file preformatted under them, and links to
 * the other files. Links are relative to the page; no network; atomic write. A run folder
 * holding a crowd (crowd.json + scene.gltf, there or one folder down) also gets an
 * interactive 3-D view, its files in PAGE_assets/ beside the page (viz_report3d.h). */
int gpdm_viz_report_write(const char *run_dir, const char *out_path, const char *title,
                          gpdm_err *err);

#endif
