/* viz_anim: animations - frames drawn with cairo into an image surface and piped as raw BGRA
 * to ffmpeg (libx264 when available, else mpeg4) for one motion, several side by side, or a
 * crowd. ffmpeg is spawned with posix_spawn; its exit status is checked; it writes a temp
 * name that is renamed into place only when everything succeeded. */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "viz/viz.h"
#include "viz/viz_impl.h"

extern char **environ;

int gpdm_viz_ffmpeg_find(char *buf, size_t bufsz)
{
    const char *env = getenv("GPDM_FFMPEG");
    if (env) { /* set (even to ""): the only candidate */
        snprintf(buf, bufsz, "%s", env);
        return env[0] && access(env, X_OK) == 0;
    }
    const char *path = getenv("PATH");
    if (path) {
        const char *p = path;
        while (*p) {
            const char *e = strchr(p, ':');
            size_t n = e ? (size_t)(e - p) : strlen(p);
            if (n > 0 && n + 8 < bufsz) {
                snprintf(buf, bufsz, "%.*s/ffmpeg", (int)n, p);
                if (access(buf, X_OK) == 0) return 1;
            }
            if (!e) break;
            p = e + 1;
        }
    }
    snprintf(buf, bufsz, "/usr/bin/ffmpeg");
    return access(buf, X_OK) == 0;
}

static int wait_child(pid_t pid, int *status)
{
    for (;;) {
        pid_t r = waitpid(pid, status, 0);
        if (r == pid) return 0;
        if (r < 0 && errno != EINTR) return -1;
    }
}

/* Spawns argv with stdin from in_fd (or /dev/null), stdout to out_fd (or /dev/null),
 * stderr to the file errpath (or /dev/null). */
static int spawn(const char *exe, char *const argv[], int in_fd, int out_fd, const char *errpath,
                 pid_t *pid)
{
    posix_spawn_file_actions_t fa;
    if (posix_spawn_file_actions_init(&fa)) return -1;
    int bad = 0;
    if (in_fd >= 0) bad |= posix_spawn_file_actions_adddup2(&fa, in_fd, 0);
    else bad |= posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    if (out_fd >= 0) bad |= posix_spawn_file_actions_adddup2(&fa, out_fd, 1);
    else bad |= posix_spawn_file_actions_addopen(&fa, 1, "/dev/null", O_WRONLY, 0);
    bad |= posix_spawn_file_actions_addopen(&fa, 2, errpath ? errpath : "/dev/null",
                                            O_WRONLY | O_CREAT | O_TRUNC, 0600);
    int rc = bad ? -1 : posix_spawn(pid, exe, &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    return rc ? -1 : 0;
}

static int cloexec_pipe(int fds[2])
{
    if (pipe(fds)) return -1;
    fcntl(fds[0], F_SETFD, FD_CLOEXEC);
    fcntl(fds[1], F_SETFD, FD_CLOEXEC);
    return 0;
}

/* 1 if this ffmpeg lists the libx264 encoder (asked once per process and binary). */
static int has_libx264(const char *exe)
{
    static char cached_exe[4096];
    static int cached = -1;
    if (cached >= 0 && !strcmp(cached_exe, exe)) return cached;
    int fds[2];
    if (cloexec_pipe(fds)) return 0;
    char *argv[] = {(char *)exe, "-hide_banner", "-encoders", NULL};
    pid_t pid;
    int found = 0;
    if (spawn(exe, argv, -1, fds[1], NULL, &pid) == 0) {
        close(fds[1]);
        char buf[8192];
        size_t keep = 0;
        for (;;) {
            ssize_t r = read(fds[0], buf + keep, sizeof buf - 1 - keep);
            if (r < 0 && errno == EINTR) continue;
            if (r <= 0) break;
            buf[keep + (size_t)r] = '\0';
            if (strstr(buf, " libx264 ")) found = 1;
            /* keep the tail so a name split across reads is still found */
            size_t len = keep + (size_t)r;
            keep = len > 16 ? 16 : len;
            memmove(buf, buf + len - keep, keep);
        }
        close(fds[0]);
        int st;
        if (wait_child(pid, &st) || !WIFEXITED(st) || WEXITSTATUS(st) != 0) found = 0;
    } else {
        close(fds[0]);
        close(fds[1]);
    }
    snprintf(cached_exe, sizeof cached_exe, "%s", exe);
    cached = found;
    return found;
}

static void last_log_line(const char *logpath, char *out, size_t n)
{
    out[0] = '\0';
    FILE *f = fopen(logpath, "r");
    if (!f) return;
    char line[512];
    while (fgets(line, sizeof line, f)) {
        size_t l = strcspn(line, "\r\n");
        line[l] = '\0';
        if (l) snprintf(out, n, "%s", line);
    }
    fclose(f);
}

int gpdm_viz_video_open(gpdm_viz_video *v, const char *path, int width, int height,
                        double fps, gpdm_err *err)
{
    memset(v, 0, sizeof *v);
    v->fd = -1;
    char exe[4096];
    if (!gpdm_viz_ffmpeg_find(exe, sizeof exe))
        return gpdm_err_set(err, GPDM_ERR_UNSUPPORTED,
                            "%s: ffmpeg not found (%s); install ffmpeg to write MP4 animations",
                            path, getenv("GPDM_FFMPEG") ? "GPDM_FFMPEG" : "not on PATH");
    if (width < 16 || height < 16 || width > 8192 || height > 8192 || (width | height) & 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "%s: video size %dx%d must be even and within 16..8192", path, width,
                            height);
    if (!(fps > 0) || fps > 1000)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: frame rate %g out of range", path, fps);
    if (strlen(path) + 40 >= sizeof v->tmp)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: path too long", path);
    snprintf(v->path, sizeof v->path, "%s", path);
    snprintf(v->tmp, sizeof v->tmp, "%s.tmp.%ld.mp4", path, (long)getpid());
    snprintf(v->log, sizeof v->log, "%s.tmp.%ld.log", path, (long)getpid());
    v->width = width;
    v->height = height;
    int x264 = has_libx264(exe);
    char size[32], rate[32];
    snprintf(size, sizeof size, "%dx%d", width, height);
    snprintf(rate, sizeof rate, "%.6g", fps);
    char *argv[40];
    int a = 0;
    argv[a++] = exe;
    argv[a++] = "-hide_banner";
    argv[a++] = "-loglevel";
    argv[a++] = "error";
    argv[a++] = "-y";
    argv[a++] = "-f";
    argv[a++] = "rawvideo";
    argv[a++] = "-pix_fmt";
    argv[a++] = "bgra";
    argv[a++] = "-s";
    argv[a++] = size;
    argv[a++] = "-r";
    argv[a++] = rate;
    argv[a++] = "-i";
    argv[a++] = "-";
    argv[a++] = "-an";
    argv[a++] = "-c:v";
    if (x264) {
        argv[a++] = "libx264";
        argv[a++] = "-preset";
        argv[a++] = "veryfast";
        argv[a++] = "-crf";
        argv[a++] = "20";
    } else {
        argv[a++] = "mpeg4";
        argv[a++] = "-q:v";
        argv[a++] = "3";
    }
    argv[a++] = "-pix_fmt";
    argv[a++] = "yuv420p";
    argv[a++] = "-movflags";
    argv[a++] = "+faststart";
    argv[a++] = "-f";
    argv[a++] = "mp4";
    argv[a++] = v->tmp;
    argv[a] = NULL;
    int fds[2];
    if (cloexec_pipe(fds))
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: pipe: %s", path, strerror(errno));
    if (spawn(exe, argv, fds[0], -1, v->log, &v->pid)) {
        int e = errno;
        close(fds[0]);
        close(fds[1]);
        v->pid = 0;
        remove(v->log);
        return gpdm_err_set(err, GPDM_ERR_UNSUPPORTED, "%s: cannot start %s: %s", path, exe,
                            strerror(e));
    }
    close(fds[0]);
    v->fd = fds[1];
    return GPDM_OK;
}

/* write all, with SIGPIPE blocked (EPIPE is reported instead of killing the process) */
static int write_all(int fd, const unsigned char *p, size_t n)
{
    sigset_t pipe_set, old;
    sigemptyset(&pipe_set);
    sigaddset(&pipe_set, SIGPIPE);
    pthread_sigmask(SIG_BLOCK, &pipe_set, &old);
    int rc = 0;
    while (n > 0) {
        ssize_t w = write(fd, p, n);
        if (w < 0) {
            if (errno == EINTR) continue;
            rc = errno;
            break;
        }
        p += w;
        n -= (size_t)w;
    }
    if (rc == EPIPE && !sigismember(&old, SIGPIPE)) {
        sigset_t pend;
        struct timespec zero = {0, 0};
        if (sigpending(&pend) == 0 && sigismember(&pend, SIGPIPE)) sigtimedwait(&pipe_set, NULL, &zero);
    }
    pthread_sigmask(SIG_SETMASK, &old, NULL);
    return rc;
}

int gpdm_viz_video_frame(gpdm_viz_video *v, cairo_surface_t *img, gpdm_err *err)
{
    if (v->fd < 0) return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: video not open", v->path);
    cairo_surface_flush(img);
    if (cairo_surface_get_type(img) != CAIRO_SURFACE_TYPE_IMAGE ||
        cairo_image_surface_get_width(img) != v->width ||
        cairo_image_surface_get_height(img) != v->height ||
        (cairo_image_surface_get_format(img) != CAIRO_FORMAT_ARGB32 &&
         cairo_image_surface_get_format(img) != CAIRO_FORMAT_RGB24))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: frame is not a %dx%d ARGB32 image",
                            v->path, v->width, v->height);
    const unsigned char *data = cairo_image_surface_get_data(img);
    int stride = cairo_image_surface_get_stride(img);
    size_t row = (size_t)v->width * 4;
    int e = 0;
    if ((size_t)stride == row) e = write_all(v->fd, data, row * (size_t)v->height);
    else
        for (int y = 0; y < v->height && !e; y++) e = write_all(v->fd, data + (size_t)y * stride, row);
    if (e) {
        char why[512];
        last_log_line(v->log, why, sizeof why);
        gpdm_viz_video_abort(v);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: ffmpeg stopped reading frames%s%s", v->path,
                            why[0] ? ": " : "", why);
    }
    v->nframes++;
    return GPDM_OK;
}

int gpdm_viz_video_close(gpdm_viz_video *v, gpdm_err *err)
{
    if (v->pid <= 0) return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: video not open", v->path);
    if (v->fd >= 0) close(v->fd);
    v->fd = -1;
    int st = 0, w = wait_child(v->pid, &st);
    v->pid = 0;
    char why[512];
    last_log_line(v->log, why, sizeof why);
    remove(v->log);
    struct stat sb;
    if (w || !WIFEXITED(st) || WEXITSTATUS(st) != 0 || stat(v->tmp, &sb) || sb.st_size == 0 ||
        v->nframes == 0) {
        remove(v->tmp);
        if (v->nframes == 0)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: no frames were written", v->path);
        if (!w && WIFSIGNALED(st))
            return gpdm_err_set(err, GPDM_ERR_IO, "%s: ffmpeg killed by signal %d", v->path,
                                WTERMSIG(st));
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: ffmpeg failed (exit %d)%s%s", v->path,
                            WIFEXITED(st) ? WEXITSTATUS(st) : -1, why[0] ? ": " : "", why);
    }
    if (rename(v->tmp, v->path)) {
        int e = errno;
        remove(v->tmp);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot rename into place: %s", v->path, strerror(e));
    }
    return GPDM_OK;
}

void gpdm_viz_video_abort(gpdm_viz_video *v)
{
    if (v->fd >= 0) close(v->fd);
    v->fd = -1;
    if (v->pid > 0) {
        kill(v->pid, SIGTERM);
        int st;
        wait_child(v->pid, &st);
        v->pid = 0;
        remove(v->tmp);
        remove(v->log);
    }
}

/* ---- animations ----------------------------------------------------------------------- */
void gpdm_viz_anim_opts_init(gpdm_viz_anim_opts *o)
{
    memset(o, 0, sizeof *o);
    o->fps = 30;
    o->view = GPDM_VIEW_SIDE;
    o->yaw_deg = NAN;
}

/* motion frame shown at video frame k */
static int motion_frame(const gpdm_viz_track *t, int k, const gpdm_viz_anim_opts *o)
{
    long f;
    if (o->every > 0) f = (long)k * o->every;
    else {
        double tfps = t->fps > 0 ? t->fps : o->fps;
        f = lround(k * tfps / o->fps);
    }
    return f >= t->nframes ? t->nframes - 1 : (int)f;
}

static int video_frames(const gpdm_viz_track *tr, int n, const gpdm_viz_anim_opts *o)
{
    int best = 1;
    for (int i = 0; i < n; i++) {
        int k;
        if (o->every > 0) k = (tr[i].nframes + o->every - 1) / o->every;
        else {
            double tfps = tr[i].fps > 0 ? tr[i].fps : o->fps;
            k = (int)floor((tr[i].nframes - 1) * o->fps / tfps) + 1;
        }
        if (k > best) best = k;
    }
    if (o->max_frames > 0 && best > o->max_frames) best = o->max_frames;
    return best;
}

static void time_stamp(cairo_t *cr, int W, int H, double t)
{
    char buf[32];
    snprintf(buf, sizeof buf, "%.2f s", t);
    gpdm_viz_rgb grey = {0.4, 0.4, 0.42};
    gpdm_viz_text(cr, W - 10, H - 10, 12, 0, 1, grey, buf);
}

static int run_video(const char *path, int W, int H, double fps, int nframes,
                     void (*draw)(cairo_t *, int, void *), void *user, gpdm_err *err)
{
    if (gpdm_viz_format_of(path) != GPDM_VIZ_FMT_MP4)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: animations are written as .mp4", path);
    cairo_surface_t *img = cairo_image_surface_create(CAIRO_FORMAT_ARGB32, W, H);
    if (cairo_surface_status(img) != CAIRO_STATUS_SUCCESS) {
        cairo_surface_destroy(img);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: cannot create a %dx%d frame", path, W, H);
    }
    gpdm_viz_video v;
    int rc = gpdm_viz_video_open(&v, path, W, H, fps, err);
    for (int k = 0; !rc && k < nframes; k++) {
        cairo_t *cr = cairo_create(img);
        gpdm_viz_rgb bg = gpdm_viz_background();
        cairo_set_source_rgb(cr, bg.r, bg.g, bg.b);
        cairo_paint(cr);
        draw(cr, k, user);
        cairo_destroy(cr);
        rc = gpdm_viz_video_frame(&v, img, err);
    }
    if (!rc) rc = gpdm_viz_video_close(&v, err);
    else if (v.pid > 0 || v.fd >= 0) gpdm_viz_video_abort(&v);
    cairo_surface_destroy(img);
    return rc;
}

typedef struct motions_ctx {
    const gpdm_viz_track *tr;
    int n, cols, pw, ph, W, H;
    gpdm_viz_camera *cams;
    double *floor; /* 4 per track */
    const gpdm_viz_anim_opts *o;
    gpdm_viz_stick_style st;
} motions_ctx;

static void draw_motions(cairo_t *cr, int k, void *user)
{
    motions_ctx *c = user;
    gpdm_viz_rgb ink = {0.15, 0.15, 0.17};
    for (int i = 0; i < c->n; i++) {
        const gpdm_viz_track *t = &c->tr[i];
        double x0 = (i % c->cols) * c->pw, y0 = (i / c->cols) * c->ph;
        cairo_save(cr);
        cairo_rectangle(cr, x0, y0, c->pw, c->ph);
        cairo_clip(cr);
        const double *b = c->floor + 4 * i;
        double sp = gpdm_viz_grid_spacing(t->unit_m, fmax(b[1] - b[0], b[3] - b[2]));
        gpdm_viz_ground_draw(cr, &c->cams[i], b[0] - sp, b[1] + sp, b[2] - sp, b[3] + sp, sp);
        int f = motion_frame(t, k, c->o);
        gpdm_viz_rgb col = gpdm_viz_palette(gpdm_viz_color_index(t->color, i));
        gpdm_viz_stick_draw(cr, &c->cams[i], t, f, NULL, col, &c->st);
        char lab[96];
        if (t->label[0]) snprintf(lab, sizeof lab, "%s", t->label);
        else if (c->n > 1) snprintf(lab, sizeof lab, "motion %d", i + 1);
        else lab[0] = '\0';
        if (c->o->title && i == 0) {
            gpdm_viz_text(cr, x0 + 10, y0 + 22, 15, 1, 0, ink, c->o->title);
            gpdm_viz_text(cr, x0 + 10, y0 + 40, 12, 1, 0, gpdm_viz_mix(col, ink, 0.35), lab);
        } else gpdm_viz_text(cr, x0 + 10, y0 + 22, 12, 1, 0, gpdm_viz_mix(col, ink, 0.35), lab);
        cairo_restore(cr);
        if (i % c->cols) {
            cairo_set_source_rgb(cr, 0.82, 0.81, 0.78);
            cairo_set_line_width(cr, 1);
            cairo_move_to(cr, x0 + 0.5, y0);
            cairo_line_to(cr, x0 + 0.5, y0 + c->ph);
            cairo_stroke(cr);
        }
    }
    double tfps = c->tr[0].fps > 0 ? c->tr[0].fps : c->o->fps;
    time_stamp(cr, c->W, c->H, motion_frame(&c->tr[0], k, c->o) / tfps);
}

int gpdm_viz_anim_motions(const char *path, const gpdm_viz_track *tracks, int n,
                          const gpdm_viz_anim_opts *oin, gpdm_err *err)
{
    gpdm_viz_anim_opts o;
    if (oin) o = *oin;
    else gpdm_viz_anim_opts_init(&o);
    if (!(o.fps > 0)) o.fps = 30;
    if (!tracks || n < 1) return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: no motion to animate", path);
    for (int i = 0; i < n; i++)
        if (!tracks[i].pos || tracks[i].nframes < 1)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: motion %d is empty", path, i + 1);
    motions_ctx c = {.tr = tracks, .n = n, .o = &o};
    c.cols = n <= 3 ? n : (int)ceil(sqrt((double)n));
    int rows = (n + c.cols - 1) / c.cols;
    c.pw = o.width > 0 ? o.width / c.cols : 640;
    c.ph = o.height > 0 ? o.height / rows : 360;
    if (c.pw < 32) c.pw = 32;
    if (c.ph < 32) c.ph = 32;
    c.W = (c.pw * c.cols + 1) & ~1;
    c.H = (c.ph * rows + 1) & ~1;
    c.cams = calloc((size_t)n, sizeof *c.cams);
    c.floor = calloc((size_t)n * 4, sizeof(double));
    double *pts = NULL;
    int rc = GPDM_OK;
    if (!c.cams || !c.floor) rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
    double yaw = o.yaw_deg;
    if (!rc && !isfinite(yaw)) {
        const gpdm_viz_track *t0 = &tracks[0];
        yaw = gpdm_viz_travel_yaw(t0->pos, t0->nframes, t0->njoints,
                                  t0->unit_m > 0 ? 0.3 / t0->unit_m : 1e-9);
    }
    double min_scale = INFINITY;
    for (int i = 0; !rc && i < n; i++) {
        const gpdm_viz_track *t = &tracks[i];
        size_t np = (size_t)((t->nframes + 3) / 4) * (size_t)t->njoints + 1, k = 0;
        free(pts);
        pts = malloc(sizeof(double) * 3 * np);
        if (!pts) {
            rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
            break;
        }
        double *b = c.floor + 4 * i;
        b[0] = b[2] = INFINITY;
        b[1] = b[3] = -INFINITY;
        for (int f = 0; f < t->nframes; f += 4)
            for (int j = 0; j < t->njoints; j++, k++) {
                const double *p = gpdm_viz_track_joint(t, f, j);
                memcpy(pts + 3 * k, p, 3 * sizeof(double));
                if (j == 0 && isfinite(p[0]) && isfinite(p[2])) {
                    b[0] = fmin(b[0], p[0]), b[1] = fmax(b[1], p[0]);
                    b[2] = fmin(b[2], p[2]), b[3] = fmax(b[3], p[2]);
                }
            }
        pts[3 * k] = pts[0], pts[3 * k + 1] = 0, pts[3 * k + 2] = pts[2];
        k++;
        gpdm_viz_camera_init(&c.cams[i], o.view, yaw, o.perspective, c.pw, c.ph);
        double top = (o.title && i == 0) ? 48 : 30;
        if (gpdm_viz_camera_fit(&c.cams[i], pts, k, (i % c.cols) * c.pw + 8,
                                (i / c.cols) * c.ph + top, c.pw - 16, c.ph - top - 24, 4))
            rc = gpdm_err_set(err, GPDM_ERR_INVALID, "%s: motion %d has no finite position", path, i + 1);
        else if (c.cams[i].scale < min_scale) min_scale = c.cams[i].scale;
    }
    free(pts);
    if (!rc) {
        /* one scale for all panels, each centred where its fit put it */
        for (int i = 0; i < n; i++) c.cams[i].scale = min_scale;
        gpdm_viz_stick_style_init(&c.st);
        rc = run_video(path, c.W, c.H, o.fps, video_frames(tracks, n, &o), draw_motions, &c, err);
    }
    free(c.cams);
    free(c.floor);
    return rc;
}

typedef struct crowd_ctx {
    const gpdm_viz_track *tr;
    int n, W, H;
    gpdm_viz_camera cam;
    gpdm_viz_crowd_opts co;
    const gpdm_viz_anim_opts *o;
} crowd_ctx;

static void draw_crowd(cairo_t *cr, int k, void *user)
{
    crowd_ctx *c = user;
    gpdm_viz_crowd_draw(cr, &c->cam, c->tr, c->n, motion_frame(&c->tr[0], k, c->o), &c->co);
}

int gpdm_viz_anim_crowd(const char *path, const gpdm_viz_track *tracks, int n,
                        const gpdm_viz_anim_opts *oin, gpdm_err *err)
{
    gpdm_viz_anim_opts o;
    if (oin) o = *oin;
    else gpdm_viz_anim_opts_init(&o);
    if (!(o.fps > 0)) o.fps = 30;
    crowd_ctx c = {.tr = tracks, .n = n, .o = &o};
    gpdm_viz_crowd_opts_init(&c.co);
    c.W = ((o.width > 0 ? o.width : 960) + 1) & ~1;
    c.H = ((o.height > 0 ? o.height : 540) + 1) & ~1;
    c.co.width = c.W;
    c.co.height = c.H;
    c.co.view = o.view == GPDM_VIEW_TOP ? GPDM_VIEW_TOP : GPDM_VIEW_THREE_QUARTER;
    c.co.perspective = o.view == GPDM_VIEW_TOP ? 0 : 1;
    c.co.title = o.title;
    int rc = gpdm_viz_crowd_camera(&c.cam, tracks, n, &c.co, err);
    if (rc) return rc;
    return run_video(path, c.W, c.H, o.fps, video_frames(tracks, n, &o), draw_crowd, &c, err);
}
