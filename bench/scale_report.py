#!/usr/bin/env python3
"""scale_report.py: bench/report/SCALE.md and scale.csv from the raw files of scripts/scale-bench.

Standard library only. Every figure comes from the run's files in the work folder
(default /tmp/scale-bench); nothing is hard-coded except the goals of issue 14 (3000
frames in <= 3 min, 10 000 frames in <= 10 min) that the figures are set against.
A part run on its own (SB_PARTS=...) leaves its metadata in meta.PART.txt; the header names
each such part whose run is not the one meta.txt describes.

    python3 bench/scale_report.py [--work DIR] [--out DIR] [--root REPO]
"""
import argparse
import csv
import glob
import json
import math
import os
import re
import subprocess

GOAL_3000_S = 180.0   # issue 14: 3000 frames learned in <= 3 min
GOAL_10000_S = 600.0  # issue 14: 10 000 frames in <= 10 min
TENK_RUN = 'all8x3_m100'  # part all8x3: the eight clips x 3 (scripts/scale-bench)


def read(path):
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return None


def kv_file(path):
    """'key value...' lines -> dict (first word = key)."""
    d = {}
    t = read(path)
    if t is None:
        return d
    for line in t.splitlines():
        if not line.strip():
            continue
        k, _, v = line.partition(' ')
        d[k] = v.strip()
    return d


def load_avg(line):
    """the three load averages of an uptime line, as a string '1.23 1.45 1.67'"""
    if not line:
        return None
    m = re.search(r'load average:\s*([\d.]+),?\s*([\d.]+),?\s*([\d.]+)', line)
    return ' '.join(m.groups()) if m else None


def run_files(base):
    """the timing, load and command of one timed run (scripts/scale-bench timed())"""
    r = {'base': base}
    t = kv_file(base + '.time')
    for k in ('wall_s', 'user_s', 'sys_s', 'maxrss_kb', 'exit'):
        if k in t:
            try:
                r[k] = float(t[k])
            except ValueError:
                pass
    # /usr/bin/time prefixes 'Command exited with non-zero status N' on failure
    ld = kv_file(base + '.load')
    r['load_before'] = load_avg(ld.get('before'))
    r['load_after'] = load_avg(ld.get('after'))
    r['cmd'] = (read(base + '.cmd') or '').strip()
    if 'user_s' in r and 'sys_s' in r:
        r['cpu_s'] = r['user_s'] + r['sys_s']
    return r


def fnum(x, fmt='%.1f'):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return '-'
    return fmt % x


def gsep(x, nd=1):
    """L with thin grouping as in docs/sparse.md"""
    if x is None:
        return '-'
    s = ('%.' + str(nd) + 'f') % x
    neg = s.startswith('-')
    ip, _, fp = s.lstrip('-').partition('.')
    groups = []
    while len(ip) > 3:
        groups.insert(0, ip[-3:])
        ip = ip[:-3]
    groups.insert(0, ip)
    return ('-' if neg else '') + ' '.join(groups) + ('.' + fp if fp else '')


# ---------------------------------------------------------------- per evaluation

def load_obj(work):
    rows, meta = [], {}
    for base in sorted(glob.glob(os.path.join(work, 'obj', 'n*.time')),
                       key=lambda p: int(re.sub(r'\D', '', os.path.basename(p)) or 0)):
        base = base[:-5]
        rf = run_files(base)
        n_key = os.path.basename(base)
        meta[n_key] = rf
        err = read(base + '.err') or ''
        for line in err.splitlines():
            if line.startswith('# device:'):
                meta['device'] = line[len('# device:'):].strip()
            if line.startswith('# openblas:'):
                meta['openblas'] = line[len('# openblas:'):].strip()
            if line.startswith('# data:'):
                rf['data'] = line[len('# data:'):].strip()
        out = read(base + '.out') or ''
        lines = [l for l in out.splitlines() if l.strip()]
        if not lines or not lines[0].startswith('N,'):
            continue
        for rec in csv.DictReader(lines):
            try:
                rows.append({'N': int(rec['N']), 'D': int(rec['D']), 'q': int(rec['q']),
                             'backend': rec['backend'], 'median_ms': float(rec['median_ms']),
                             'min_ms': float(rec['min_ms']), 'iqr_ms': float(rec['iqr_ms']),
                             'create_ms': float(rec['create_ms']), 'mflop': float(rec['mflop']),
                             'gflops': float(rec['gflops_median']), 'f': float(rec['f']),
                             'run': n_key})
            except (KeyError, ValueError):
                continue
    return rows, meta


def obj_derived(rows):
    """per row: time ratio to the exact reference (ref) and to ref-2t at the same N, |L - L_ref|
    / |L_ref|; for the -cl rows of a sparse M also against their reference dtcM"""
    by = {(r['N'], r['backend']): r for r in rows}
    for r in rows:
        ref = by.get((r['N'], 'ref'))
        ref2 = by.get((r['N'], 'ref-2t'))
        r['vs_ref'] = r['median_ms'] / ref['median_ms'] if ref else None
        r['vs_ref2t'] = r['median_ms'] / ref2['median_ms'] if ref2 else None
        r['dL_ref'] = abs(r['f'] - ref['f']) / abs(ref['f']) if ref and r['backend'] != 'ref' else None
        r['vs_base'] = r['dL_base'] = None
        m = re.match(r'^(dtc\d+)-cl$', r['backend'])
        if m and (r['N'], m.group(1)) in by:
            b = by[(r['N'], m.group(1))]
            r['vs_base'] = r['median_ms'] / b['median_ms']
            r['dL_base'] = abs(r['f'] - b['f']) / abs(b['f'])
        elif r['backend'] in ('cl', 'cl-wg') and ref:
            r['vs_base'] = r['vs_ref']
            r['dL_base'] = r['dL_ref']
    return by


# ---------------------------------------------------------------- learning runs

FINAL_RE = re.compile(r'gpdm: wrote (\S+) \(N (\d+) frames in (\d+) sequence\(s\), D (\d+), q (\d+), '
                      r'lambda ([\d.eE+-]+); L ([\d.eE+-]+) -> ([\d.eE+-]+) in (\d+) iterations'
                      r'(?:, resumed at \d+)?, ([\w-]+), ([\d.]+) s, backend (.*)\)\s*$')
ITER_RE = re.compile(r'^iter\s+(\d+)\s+L\s+(\S+)')


def parse_model(path):
    """scalars and the last curve row of a model file (docs/model-format.md)"""
    t = read(path)
    if t is None:
        return None
    m = {}
    lines = t.splitlines()
    for i, line in enumerate(lines):
        k, _, v = line.partition(' ')
        if k in ('N', 'D', 'q', 'S', 'iterations', 'learn.inducing', 'learn.subsample',
                 'motions'):
            m[k] = int(v.split()[0])
        elif k in ('objective', 'objective_init', 'gnorm_inf', 'lambda', 'jitter_y', 'jitter_x'):
            m[k] = float(v.split()[0])
        elif k in ('stop_reason', 'learn.sparse', 'learn.inducing_placement', 'learn.backend'):
            m[k] = v.strip()
        elif k == 'curve':
            nr = int(v.split()[0])
            if nr > 0:
                last = lines[i + nr].split()
                m['curve_last'] = [float(x) for x in last]
                first = lines[i + 1].split()
                m['curve_first'] = [float(x) for x in first]
    return m


def parse_learn_err(text):
    """final line, progress lines (iterations, accepted, rejected), notes"""
    r = {'iters_seen': 0, 'accepted': 0, 'rejected': 0, 'accepted_last': None, 'notes': []}
    if not text:
        return r
    for line in text.splitlines():
        m = ITER_RE.match(line)
        if m:
            r['iters_seen'] += 1
            acc = '(rejected)' not in line
            if acc:
                r['accepted'] += 1
            else:
                r['rejected'] += 1
            r['accepted_last'] = acc
            continue
        m = FINAL_RE.search(line)
        if m:
            r.update({'N': int(m.group(2)), 'S': int(m.group(3)), 'D': int(m.group(4)),
                      'q': int(m.group(5)), 'L_init': float(m.group(7)),
                      'L_final': float(m.group(8)), 'iterations': int(m.group(9)),
                      'stop': m.group(10), 'opt_s': float(m.group(11)),
                      'backend': m.group(12)})
            continue
        if line.startswith('gpdm: note:') or line.startswith('gpdm: sparse objective') \
                or line.startswith('gpdm: learning from'):
            r['notes'].append(line)
        m2 = re.search(r'(\d+) evaluation\(s\) failed', line)
        if m2:
            r['n_failed'] = int(m2.group(1))
    # SCG (model/opt_scg.c): 1 evaluation at the start, 1 trial per iteration, and a curvature
    # probe at the first iteration and after every accepted step that is not the last one
    if r['iters_seen'] > 0:
        probes = 1 + r['accepted'] - (1 if r['accepted_last'] else 0)
        r['evals'] = 1 + r['iters_seen'] + probes
    return r


def load_learn(work):
    runs = {}
    for tpath in sorted(glob.glob(os.path.join(work, 'learn', '*.time'))):
        base = tpath[:-5]
        name = os.path.basename(base)
        if '.' in name:  # the exact-view runs: NAME.exinfo, NAME.exrms
            continue
        r = run_files(base)
        r['name'] = name
        r['err'] = parse_learn_err(read(base + '.err'))
        r['err_tail'] = (read(base + '.err') or '').strip().splitlines()[-1:] or ['']
        r['model'] = parse_model(base + '.gpdm')
        info = read(base + '.info.json')
        try:
            r['info'] = json.loads(info) if info else None
        except ValueError:
            r['info'] = None
        # exact view of a sparse model
        exi = base + '.exinfo'
        if os.path.exists(exi + '.time'):
            r['exinfo_run'] = run_files(exi)
            try:
                r['exinfo'] = json.loads(read(exi + '.out') or '')
            except ValueError:
                r['exinfo'] = None
        if os.path.exists(base + '.exrms.time'):
            r['exrms_run'] = run_files(base + '.exrms')
            r['exrms_model'] = parse_model(base + '.exactrms.gpdm')
        r['exact_skipped'] = (read(base + '.exact.skipped') or '').strip() or None
        runs[name] = r
    return runs


def learn_figures(r):
    """the figures of one learning run, None where missing"""
    e, m = r['err'], r['model'] or {}
    f = {}
    f['N'] = e.get('N', m.get('N'))
    f['S'] = e.get('S', m.get('S'))
    f['D'] = e.get('D', m.get('D'))
    f['M'] = m.get('learn.inducing', 0)
    f['sparse_form'] = m.get('learn.sparse') if f['M'] else None
    f['placement'] = m.get('learn.inducing_placement') if f['M'] else None
    f['subsample'] = m.get('learn.subsample')
    f['iterations'] = e.get('iterations', m.get('iterations'))
    f['stop'] = e.get('stop', m.get('stop_reason'))
    f['evals'] = e.get('evals')
    f['n_failed'] = e.get('n_failed', 0)
    f['wall_s'] = r.get('wall_s')
    f['cpu_s'] = r.get('cpu_s')
    f['maxrss_mb'] = r['maxrss_kb'] / 1024.0 if r.get('maxrss_kb') else None
    f['opt_s'] = e.get('opt_s')
    f['backend'] = e.get('backend')
    f['L_init'] = e.get('L_init', m.get('objective_init'))
    f['L'] = m.get('objective', e.get('L_final'))
    info = r.get('info') or {}
    f['L_info'] = (info.get('terms') or {}).get('total')
    f['L_info_form'] = info.get('terms_form')
    cl = m.get('curve_last')
    f['rms_learned'] = cl[3] if cl and cl[3] >= 0 else None
    cf = m.get('curve_first')
    f['rms_pca'] = cf[3] if cf and cf[3] >= 0 else None
    if f['M']:
        exi = r.get('exinfo') or {}
        f['L_exact'] = (exi.get('terms') or {}).get('total')
        xm = r.get('exrms_model') or {}
        xl = xm.get('curve_last')
        f['rms_exact'] = xl[3] if xl and xl[3] >= 0 else None
        f['L_exact_resume'] = xl[1] if xl else None
    else:
        f['L_exact'] = f['L_info'] if f['L_info'] is not None else f['L']
        f['rms_exact'] = f['rms_learned']
        f['L_exact_resume'] = None
    f['s_per_eval'] = f['opt_s'] / f['evals'] if f['opt_s'] and f['evals'] else None
    return f


# ---------------------------------------------------------------- report

def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--work', default=os.environ.get('SB_WORK', '/tmp/scale-bench'))
    ap.add_argument('--out', default='bench/report')
    ap.add_argument('--root', default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    a = ap.parse_args()
    work, out = a.work, a.out
    if not os.path.isabs(out):
        out = os.path.join(a.root, out)
    os.makedirs(out, exist_ok=True)

    meta = kv_file(os.path.join(work, 'meta.txt'))
    obj_rows, obj_meta = load_obj(work)
    obj_by = obj_derived(obj_rows)
    runs = load_learn(work)
    figs = {n: learn_figures(r) for n, r in runs.items()}

    cw = []  # scale.csv: part, item, quantity, value, unit
    md = []
    P = md.append

    commit = meta.get('commit')
    if not commit:
        try:
            commit = subprocess.run(['git', '-C', a.root, 'rev-parse', 'HEAD'],
                                    capture_output=True, text=True).stdout.strip()
        except OSError:
            commit = 'unknown'
    dirty = meta.get('dirty', '?')
    quick = meta.get('quick') == '1'

    P('# Learning at scale (issue 14)')
    P('')
    P('Generated by `scripts/scale-bench` (`bench/scale_report.py`) from the raw files in '
      '`%s`; every figure below is read from that run\'s files.' % work)
    if quick:
        P('')
        P('**SMOKE RUN (`SB_QUICK=1`): small sizes and %s iterations - not the measurement.**'
          % meta.get('iters', '?'))
    P('')
    P('- date: %s to %s (UTC)' % (meta.get('start', '?'), meta.get('end', '(not finished)')))
    P('- commit: `%s`%s' % (commit, '' if dirty in ('0', '?') else
                             ' plus a working tree with %s changed/untracked paths' % dirty))
    P('- machine: %s, %s CPUs online; OpenCL device of the cl rows: %s; OpenBLAS: %s'
      % (meta.get('cpu', '?'), meta.get('nproc', '?'), obj_meta.get('device', '-'),
         obj_meta.get('openblas', '-')))
    P('- load average (1/5/15 min) at the start: %s; at the end: %s (per run below)'
      % (load_avg(meta.get('uptime_start')) or '-', load_avg(meta.get('uptime_end')) or '-'))
    P('- binaries: `%s` (gpdm built %s, bench/bench_objective built %s); niceness %s; data `%s`'
      % (meta.get('build', '?'), meta.get('bin_gpdm', '?'), meta.get('bin_bench_objective', '?'),
         meta.get('nice', '?'), meta.get('data', '?')))
    if meta.get('parts'):
        P('- parts of that run: %s' % meta['parts'])
    # parts run on their own later (SB_PARTS=...): their own metadata
    part_meta = {}
    for mp in sorted(glob.glob(os.path.join(work, 'meta.*.txt'))):
        part = os.path.basename(mp)[len('meta.'):-len('.txt')]
        pm = kv_file(mp)
        if pm and pm.get('start') != meta.get('start'):
            part_meta[part] = pm
    for part, pm in sorted(part_meta.items()):
        pd = pm.get('dirty', '?')
        P('- part `%s` run on its own (`SB_PARTS=%s`): %s to %s (UTC); commit `%s`%s; binaries '
          '`%s` (gpdm built %s); niceness %s; %s iterations; load average at its start %s, at '
          'its end %s' % (
              part, (pm.get('parts') or part).replace(' ', ','), pm.get('start', '?'),
              pm.get('end', '(not finished)'), pm.get('commit', '?'),
              '' if pd in ('0', '?') else ' plus a working tree with %s changed/untracked paths' % pd,
              pm.get('build', '?'), pm.get('bin_gpdm', '?'), pm.get('nice', '?'),
              pm.get('iters', '?'), load_avg(pm.get('uptime_start')) or '-',
              load_avg(pm.get('uptime_end')) or '-'))
        if pm.get('quick') == '1':
            P('  **SMOKE RUN (`SB_QUICK=1`) for this part - not the measurement.**')
    P('')
    for k in ('start', 'end', 'commit', 'dirty', 'bin_gpdm', 'bin_bench_objective', 'cpu', 'nproc',
              'iters', 'nice', 'quick'):
        if k in meta:
            cw.append(('meta', k, k, meta[k], ''))
    cw.append(('meta', 'load_start', 'load_1_5_15', load_avg(meta.get('uptime_start')) or '', ''))
    cw.append(('meta', 'load_end', 'load_1_5_15', load_avg(meta.get('uptime_end')) or '', ''))
    for part, pm in sorted(part_meta.items()):
        for k in ('start', 'end', 'parts', 'commit', 'dirty', 'build', 'bin_gpdm', 'iters', 'nice',
                  'quick'):
            if k in pm:
                cw.append(('meta_' + part, k, k, pm[k], ''))
        cw.append(('meta_' + part, 'load_start', 'load_1_5_15', load_avg(pm.get('uptime_start')) or '', ''))
        cw.append(('meta_' + part, 'load_end', 'load_1_5_15', load_avg(pm.get('uptime_end')) or '', ''))

    # ---- 1. per evaluation
    P('## 1. One objective + gradient evaluation (synthetic data)')
    P('')
    if obj_rows:
        data = next((v.get('data') for k, v in obj_meta.items()
                     if isinstance(v, dict) and v.get('data')), None)
        P('`bench_objective` (bench/README.md): %s. Median wall time per evaluation over the '
          'timed repeats; `ref` = the exact reference on one thread, `ref-2t` on two, `cl` / '
          '`cl-wg` = the exact OpenCL forms, `dtcM` = the sparse DTC objective with M inducing '
          'points, `dtcM-cl` its OpenCL form. "x exact" = this row\'s time / `ref`\'s at the same '
          'N (below 1: faster); "dL exact" = |L - L_ref| / |L_ref|; for a `-cl` row "x own ref" '
          'and "dL own ref" compare it with its reference form (`dtcM`, or `ref` for `cl`). '
          'Exact rows only up to N %s (the N x N matrices).' % (data or '-', '?' if not obj_rows else
                                                                  max([r['N'] for r in obj_rows if r['backend'] == 'ref'] or [0])))
        P('')
        P('| N | row | median ms | IQR ms | min ms | x exact (ref) | x ref-2t | dL exact | x own ref | dL own ref | repeats (warm-up) |')
        P('|---|---|---|---|---|---|---|---|---|---|---|')

        def bkey(b):
            order = {'ref': 0, 'ref-2t': 1, 'cl': 2, 'cl-wg': 3}
            if b in order:
                return (order[b], 0, 0)
            m = re.match(r'dtc(\d+)(-cl)?', b)
            return (4, int(m.group(1)), 1 if m.group(2) else 0) if m else (9, 0, 0)
        for r in sorted(obj_rows, key=lambda r: (r['N'], bkey(r['backend']))):
            cmd = obj_meta.get(r['run'], {}).get('cmd', '')
            mr = re.search(r'--reps (\d+) --warmup (\d+)', cmd)
            reps = '%s (%s)' % mr.groups() if mr else '-'
            P('| %d | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |' % (
                r['N'], r['backend'], fnum(r['median_ms'], '%.2f'), fnum(r['iqr_ms'], '%.2f'),
                fnum(r['min_ms'], '%.2f'),
                fnum(r['vs_ref'], '%.3g') if r['backend'] != 'ref' else '1',
                fnum(r['vs_ref2t'], '%.3g'),
                fnum(r['dL_ref'], '%.1e'), fnum(r['vs_base'], '%.3g'),
                fnum(r['dL_base'], '%.1e'), reps))
            item = 'N%d_%s' % (r['N'], r['backend'])
            for q, v, u in (('median', r['median_ms'], 'ms'), ('iqr', r['iqr_ms'], 'ms'),
                            ('min', r['min_ms'], 'ms'), ('create', r['create_ms'], 'ms'),
                            ('mflop', r['mflop'], 'MFLOP'), ('gflops', r['gflops'], 'GFLOP/s'),
                            ('L', r['f'], ''), ('time_vs_ref', r['vs_ref'], 'ratio'),
                            ('time_vs_ref2t', r['vs_ref2t'], 'ratio'),
                            ('dL_rel_ref', r['dL_ref'], ''), ('time_vs_own_ref', r['vs_base'], 'ratio'),
                            ('dL_rel_own_ref', r['dL_base'], '')):
                if v is not None:
                    cw.append(('eval', item, q, repr(v), u))
        P('')
        P('| run | wall s | CPU s | max RSS MB | load before | load after |')
        P('|---|---|---|---|---|---|')
        for k in sorted((k for k in obj_meta if k.startswith('n')), key=lambda s: int(s[1:])):
            v = obj_meta[k]
            P('| `bench_objective --sizes %s` | %s | %s | %s | %s | %s |' % (
                k[1:], fnum(v.get('wall_s')), fnum(v.get('cpu_s')),
                fnum(v['maxrss_kb'] / 1024.0 if v.get('maxrss_kb') else None, '%.0f'),
                v.get('load_before') or '-', v.get('load_after') or '-'))
            for q in ('wall_s', 'cpu_s', 'maxrss_kb'):
                if v.get(q) is not None:
                    cw.append(('eval_run', k, q, repr(v[q]), ''))
            cw.append(('eval_run', k, 'load_before', v.get('load_before') or '', ''))
            cw.append(('eval_run', k, 'load_after', v.get('load_after') or '', ''))
    else:
        P('(no per-evaluation results in %s/obj)' % work)
    P('')

    # ---- 2. learning runs
    P('## 2. Whole learning runs on the CMU clips (`gpdm learn`, SCG)')
    P('')
    labels = {'all8_m100': 'a. eight clips, full rate, M 100',
              'walks_exact': 'b. three walks, subsample 2, exact',
              'walks_m100': 'b. three walks, subsample 2, M 100',
              'walks_m200': 'b. three walks, subsample 2, M 200'}
    order = [n for n in ('all8_m100', 'walks_exact', 'walks_m100', 'walks_m200') if n in runs]
    order += sorted(n for n in runs if n not in order and n != TENK_RUN)
    if order:
        P('Wall and CPU (user + sys) time of the whole command from `/usr/bin/time`, data '
          'reading and PCA start included; "opt s" = the optimisation time `gpdm learn` reports '
          'in its last line. "L learned" = the model\'s objective (the sparse L for a sparse '
          'model). "exact L" = the exact objective at the learned state: for a sparse model '
          '`gpdm info` on a copy of the model file without its `learn.inducing` / `learn.sparse` '
          '/ `learn.inducing_placement` keys and its curve (for the sparse model itself '
          '`gpdm info` prints the sparse L\'s terms, the same total as "L learned"). RMS: '
          'reconstruction RMS of the training poses over the angle columns, degrees (the '
          'model\'s learning curve, last row: the sparse predictive mean for a sparse model); '
          '"RMS exact pred." = the exact predictor\'s at the same state (the curve row that '
          '`gpdm learn --resume` of that copy with no iterations left records). Evaluations are '
          'counted from the progress lines (SCG, model/opt_scg.c: one at the start, one trial '
          'per iteration, a curvature probe at the first iteration and after each accepted '
          'step).')
        P('')
        P('| run | N frames (seq) | D | M | backend | iterations (stop) | evaluations | wall s | CPU s | opt s | s / eval | max RSS MB | L learned | exact L | RMS deg (as learned) | RMS deg exact pred. | load before | load after |')
        P('|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|')
        for n in order:
            f, r = figs[n], runs[n]
            P('| %s | %s (%s) | %s | %s | %s | %s (%s) | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |' % (
                labels.get(n, n), f['N'] if f['N'] is not None else '-', f['S'] or '-',
                f['D'] or '-', f['M'] or 'exact',
                re.sub(r' \(auto: [^)]*\)', ' (auto)', f['backend'] or '-'), f['iterations'] if f['iterations'] is not None else '-',
                f['stop'] or '-', f['evals'] or '-', fnum(f['wall_s']), fnum(f['cpu_s']),
                fnum(f['opt_s']), fnum(f['s_per_eval'], '%.4f'), fnum(f['maxrss_mb'], '%.0f'),
                gsep(f['L']), gsep(f['L_exact']) if f['L_exact'] is not None else
                ('not evaluated' if not r.get('exact_skipped') else 'skipped'),
                fnum(f['rms_learned'], '%.3f'), fnum(f['rms_exact'], '%.3f'),
                r.get('load_before') or '-', r.get('load_after') or '-'))
            for q, v in f.items():
                if v is not None and not isinstance(v, str):
                    cw.append(('learn', n, q, repr(v), ''))
                elif isinstance(v, str):
                    cw.append(('learn', n, q, v, ''))
            cw.append(('learn', n, 'load_before', r.get('load_before') or '', ''))
            cw.append(('learn', n, 'load_after', r.get('load_after') or '', ''))
        P('')
        # exact-view costs and checks
        ex = [n for n in order if runs[n].get('exinfo_run') or runs[n].get('exrms_run')
              or runs[n].get('exact_skipped')]
        if ex:
            P('The exact figures of the sparse models were computed after the timed runs (not '
              'part of their time):')
            P('')
            for n in ex:
                r, f = runs[n], figs[n]
                if r.get('exact_skipped'):
                    P('- %s: %s' % (n, r['exact_skipped']))
                    continue
                a1, a2 = r.get('exinfo_run') or {}, r.get('exrms_run') or {}
                chk = ''
                if f.get('L_exact') is not None and f.get('L_exact_resume') is not None:
                    chk = '; the resumed copy\'s L %s (%s the info total)' % (
                        gsep(f['L_exact_resume']),
                        'equal to' if abs(f['L_exact_resume'] - f['L_exact']) <= 1e-6 * abs(f['L_exact'])
                        else 'DIFFERENT from')
                dl = ''
                if f.get('L_exact') is not None and f.get('L') is not None:
                    dl = '; exact L - sparse L = %s (%.2f %% of |exact L|)' % (
                        gsep(f['L_exact'] - f['L']), 100 * abs(f['L_exact'] - f['L']) / abs(f['L_exact']))
                    cw.append(('learn', n, 'exact_minus_sparse_L', repr(f['L_exact'] - f['L']), ''))
                P('- %s: `gpdm info` of the copy %s s wall, the resume %s s wall%s%s' % (
                    n, fnum(a1.get('wall_s')), fnum(a2.get('wall_s')), chk, dl))
            P('')
        # beside the exact model
        if 'walks_exact' in figs:
            fe = figs['walks_exact']
            P('Beside the exact model (three walks, subsample 2):')
            P('')
            P('| run | wall / exact\'s | CPU / exact\'s | exact L - exact run\'s L | RMS exact pred. - exact run\'s |')
            P('|---|---|---|---|---|')
            for n in ('walks_m100', 'walks_m200'):
                if n not in figs:
                    continue
                f = figs[n]
                rw = f['wall_s'] / fe['wall_s'] if f['wall_s'] and fe['wall_s'] else None
                rc = f['cpu_s'] / fe['cpu_s'] if f['cpu_s'] and fe['cpu_s'] else None
                dL = f['L_exact'] - fe['L_exact'] if f['L_exact'] is not None and fe['L_exact'] is not None else None
                dr = f['rms_exact'] - fe['rms_exact'] if f['rms_exact'] is not None and fe['rms_exact'] is not None else None
                P('| %s | %s | %s | %s | %s |' % (labels.get(n, n), fnum(rw, '%.3f'), fnum(rc, '%.3f'),
                                                 gsep(dL) if dL is not None else '-',
                                                 fnum(dr, '%+.3f')))
                for q, v in (('wall_vs_exact', rw), ('cpu_vs_exact', rc),
                             ('exactL_minus_exact_run', dL), ('rms_exact_minus_exact_run', dr)):
                    if v is not None:
                        cw.append(('learn', n, q, repr(v), ''))
            P('')
    else:
        P('(no learning runs in %s/learn)' % work)
        P('')

    # ---- 3. 10 000 frames
    P('## 3. 10 000 frames')
    P('')
    fa = figs.get('all8_m100')
    ft, rt = figs.get(TENK_RUN), runs.get(TENK_RUN)
    n_a = fa['N'] if fa and fa.get('N') is not None else None
    tenk_ok = None  # the measured goal: True / False, None where not measured
    if rt is not None:
        n_mot = len(re.findall(r'(?:^| )-m ', rt.get('cmd') or ''))
        P('**Measured** (part `all8x3` of `scripts/scale-bench`): one `gpdm learn` run on the '
          'eight clips of run (a), **each given three times** (`-m` repeated: %s sequences), '
          'full rate, `--inducing %s --inducing-placement %s`, %s iterations. These are not '
          '10 000 distinct frames: the run measures the time and memory of learning at N %s '
          '(the sparse cost is O(N M^2), and a repeated frame costs as much in an evaluation '
          'as a new one), not what a model of 10 000 distinct frames would learn or look like. '
          'Columns as in section 2; "RMS deg (PCA start)" = the learning curve\'s first row. No '
          'exact L / exact-predictor RMS for it: the exact view needs the N x N matrices '
          '(%s MB each at this N, O(N^3) time), so the script skips it above `SB_EXACT_VIEW_MAX`%s.' % (
              ft['S'] or n_mot or '?', ft['M'] or '?', ft['placement'] or '?',
              ft['iterations'] if ft['iterations'] is not None else '?',
              ft['N'] if ft['N'] is not None else '?',
              fnum(ft['N'] ** 2 * 8 / 1e6, '%.0f') if ft['N'] else '?',
              ' (`%s`)' % rt['exact_skipped'] if rt.get('exact_skipped') else ''))
        P('')
        P('| run | N frames (seq) | D | M | backend | iterations (stop) | evaluations | wall s | CPU s | opt s | s / eval | max RSS MB | L learned | RMS deg (as learned) | RMS deg (PCA start) | load before | load after | goal <= %.0f s (wall) |' % GOAL_10000_S)
        P('|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|')
        done = rt.get('exit') == 0.0 and ft['N'] is not None and ft['wall_s'] is not None
        if done:
            tenk_ok = ft['wall_s'] <= GOAL_10000_S and ft['N'] >= 10000
        tenk_quick = (part_meta.get('all8x3') or meta).get('quick') == '1'
        P('| c. the eight clips x 3, full rate, M %s | %s (%s) | %s | %s | %s | %s (%s) | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |' % (
            ft['M'] or '?', ft['N'] if ft['N'] is not None else '-', ft['S'] or n_mot or '-',
            ft['D'] or '-', ft['M'] or '-',
            re.sub(r' \(auto: [^)]*\)', ' (auto)', ft['backend'] or '-'),
            ft['iterations'] if ft['iterations'] is not None else '-', ft['stop'] or '-',
            ft['evals'] or '-', fnum(ft['wall_s']), fnum(ft['cpu_s']), fnum(ft['opt_s']),
            fnum(ft['s_per_eval'], '%.4f'), fnum(ft['maxrss_mb'], '%.0f'), gsep(ft['L']),
            fnum(ft['rms_learned'], '%.3f'), fnum(ft['rms_pca'], '%.3f'),
            rt.get('load_before') or '-', rt.get('load_after') or '-',
            ('**met**' if tenk_ok else '**not met**') + (' (SMOKE RUN)' if tenk_quick else '') if done else
            'not measured: the run exited %s (%s)' % (fnum(rt.get('exit'), '%.0f'),
                                                      rt['err_tail'][0][:120])))
        for q, v in ft.items():
            if v is not None:
                cw.append(('learn', TENK_RUN, q, v if isinstance(v, str) else repr(v), ''))
        cw.append(('learn', TENK_RUN, 'load_before', rt.get('load_before') or '', ''))
        cw.append(('learn', TENK_RUN, 'load_after', rt.get('load_after') or '', ''))
        P('')
        if done:
            share = ft['cpu_s'] / ft['wall_s'] if ft['cpu_s'] and ft['wall_s'] else None
            if share is not None:
                P('CPU / wall %.2f: the sparse objective runs on one thread, so below 1 the '
                  'machine\'s other work took the rest of its core (the load averages beside '
                  'the row); the CPU time is the figure that load does not move much.' % share)
                P('')
                cw.append(('learn', TENK_RUN, 'cpu_over_wall', repr(share), 'ratio'))
            extra = []
            if fa and fa.get('s_per_eval') and ft.get('s_per_eval') and fa.get('N'):
                extra.append('%.1f ms of optimisation time per evaluation against run (a)\'s %.1f '
                             'ms at N %d: x %.2f for x %.2f the frames' % (
                                 1000 * ft['s_per_eval'], 1000 * fa['s_per_eval'], fa['N'],
                                 ft['s_per_eval'] / fa['s_per_eval'], ft['N'] / fa['N']))
            if fa and fa.get('cpu_s') and ft.get('cpu_s') and fa.get('evals') and ft.get('evals'):
                ca, ct = fa['cpu_s'] / fa['evals'], ft['cpu_s'] / ft['evals']
                extra.append('the whole command\'s CPU time per evaluation (start included), which '
                             'the load moves less: %.1f ms against run (a)\'s %.1f ms, x %.2f' % (
                                 1000 * ct, 1000 * ca, ct / ca))
                cw.append(('learn', TENK_RUN, 'cpu_per_eval_vs_a', repr(ct / ca), 'ratio'))
            if fa and fa.get('maxrss_mb') and ft.get('maxrss_mb'):
                extra.append('max RSS %.0f MB against run (a)\'s %.0f MB (one N x N matrix of '
                             'doubles at this N would be %.0f MB)' % (
                                 ft['maxrss_mb'], fa['maxrss_mb'], ft['N'] ** 2 * 8 / 1e6))
            if extra:
                P('Beside run (a): ' + '; '.join(extra) + '.')
                P('')
    else:
        P('No measured run of ~10 000 frames in %s/learn (part `all8x3`: `SB_PARTS=all8x3 bash '
          'scripts/scale-bench`).' % work)
        P('')

    # the synthetic estimate, a cross-check beside the measurement
    P('### Cross-check: the ESTIMATE from the synthetic per-evaluation time')
    P('')
    P('Not a measurement: the synthetic per-evaluation time at N 10 000 (section 1, D 50, q 3, '
      'one sequence) times the number of evaluations run (a) (the eight clips once, %s frames) '
      'made in its %s iterations.' % (
          n_a if n_a is not None else '?',
          fa['iterations'] if fa and fa.get('iterations') is not None else '?'))
    P('')
    P('The synthetic problem is one sequence of D 50, q 3; run (a) has %s sequences of D %s, '
      'q %s, so its evaluations cost somewhat differently at the same N (the lines below the '
      'table compare the two).' % (
          fa['S'] if fa else '?', fa['D'] if fa else '?',
          (runs['all8_m100']['model'] or {}).get('q', '?') if 'all8_m100' in runs else '?'))
    P('')
    est = {}
    ev_a = fa.get('evals') if fa else None
    P('| M | ms / evaluation at N 10 000 (synthetic) | evaluations (run a) | ESTIMATE s | goal <= %.0f s |' % GOAL_10000_S)
    P('|---|---|---|---|---|')
    for r in sorted((r for r in obj_rows if r['N'] == 10000 and re.match(r'^dtc\d+$', r['backend'])),
                    key=lambda r: int(r['backend'][3:])):
        M = int(r['backend'][3:])
        e_s = r['median_ms'] * ev_a / 1000.0 if ev_a else None
        est[M] = e_s
        P('| %d%s | %.1f | %s | %s | %s |' % (M, ' (run a\'s M)' if fa and M == fa.get('M') else '',
                                             r['median_ms'], ev_a or '-', fnum(e_s, '%.0f'),
                                             '-' if e_s is None else ('met (estimate)' if e_s <= GOAL_10000_S else 'not met (estimate)')))
        if e_s is not None:
            cw.append(('estimate', 'N10000_dtc%d' % M, 'seconds_estimate', repr(e_s), 's'))
    P('')
    lin = None
    if fa and fa.get('wall_s') and fa.get('N'):
        lin = fa['wall_s'] * 10000.0 / fa['N']
        P('Also an ESTIMATE: run (a)\'s wall time scaled linearly in N (the sparse cost is '
          'O(N M^2)) to 10 000 frames: %.0f s wall (CPU %s s).' % (
              lin, fnum(fa['cpu_s'] * 10000.0 / fa['N'], '%.0f') if fa.get('cpu_s') else '-'))
        cw.append(('estimate', 'N10000_linear_from_a', 'wall_seconds_estimate', repr(lin), 's'))
        # synthetic vs real per-evaluation
        syn = [r for r in obj_rows if r['backend'] == 'dtc%d' % fa['M']]
        if syn and fa.get('s_per_eval'):
            near = min(syn, key=lambda r: abs(r['N'] - fa['N']))
            P('Run (a) spent %.1f ms of optimisation time per evaluation at N %d (learning curve '
              'and progress included); the synthetic dtc%d evaluation at N %d takes %.1f ms.' % (
                  1000 * fa['s_per_eval'], fa['N'], fa['M'], near['N'], near['median_ms']))
        if ft and tenk_ok is not None and ft.get('N'):
            lin_t = fa['wall_s'] * ft['N'] / fa['N']
            e_t = est.get(ft['M'])
            P('Against the measurement (run c, N %d): run (a) scaled linearly to N %d gives %.0f s '
              'wall, measured %.0f s wall, %.0f s CPU (x %.2f wall, x %.2f CPU)%s.' % (
                  ft['N'], ft['N'], lin_t, ft['wall_s'], ft['cpu_s'], ft['wall_s'] / lin_t,
                  ft['cpu_s'] / lin_t,
                  '; the synthetic ESTIMATE at N 10 000, M %d: %.0f s (measured / estimate x %.2f '
                  'wall, x %.2f CPU, at %d against 10 000 frames)' % (
                      ft['M'], e_t, ft['wall_s'] / e_t, ft['cpu_s'] / e_t, ft['N'])
                  if e_t else ''))
            cw.append(('estimate', 'N%d_linear_from_a' % ft['N'], 'wall_seconds_estimate', repr(lin_t), 's'))
    P('')

    # ---- goals
    P('## Goals of issue 14 against the figures')
    P('')
    P('| goal | figure | state |')
    P('|---|---|---|')
    if fa and fa.get('wall_s') is not None:
        ok = fa['wall_s'] <= GOAL_3000_S and (fa['N'] or 0) >= 3000
        P('| 3000 frames learned in <= 3 min | run (a): N %s, M %s, %s iterations: %.1f s wall, %s s CPU | %s |' % (
            fa['N'], fa['M'], fa['iterations'], fa['wall_s'], fnum(fa['cpu_s']),
            'met' if ok else 'not met'))
        cw.append(('goal', '3000_frames_3min', 'met', '1' if ok else '0', ''))
    else:
        P('| 3000 frames learned in <= 3 min | run (a) missing | not measured |')
    if 'walks_exact' in figs and any(n in figs for n in ('walks_m100', 'walks_m200')):
        P('| sparse beside the exact model where it fits | run (b): exact, %s on the same %s frames | rows above |' % (
            ', '.join('M %d' % figs[n]['M'] for n in ('walks_m100', 'walks_m200') if n in figs),
            figs['walks_exact']['N']))
    else:
        P('| sparse beside the exact model where it fits | run (b) missing | not measured |')
    e_s = est.get(fa['M']) if fa else None
    if tenk_ok is not None:
        P('| 10 000 frames in <= 10 min | run (c), the eight clips x 3 (repeats, not 10 000 distinct frames): N %s, M %s, %s iterations: %.1f s wall, %s s CPU, max RSS %s MB%s | %s (measured) |' % (
            ft['N'], ft['M'], ft['iterations'], ft['wall_s'], fnum(ft['cpu_s']),
            fnum(ft['maxrss_mb'], '%.0f'),
            '; cross-check ESTIMATE %.0f s' % e_s if e_s is not None else '',
            ('met' if tenk_ok else 'not met') + (' - SMOKE RUN' if tenk_quick else '')))
        cw.append(('goal', '10000_frames_10min', 'met', '1' if tenk_ok else '0', ''))
    elif rt is not None:
        P('| 10 000 frames in <= 10 min | run (c), the eight clips x 3, failed (exit %s)%s | not measured |' % (
            fnum(rt.get('exit'), '%.0f'),
            '; ESTIMATE %.0f s (M %d)' % (e_s, fa['M']) if e_s is not None else ''))
    elif e_s is not None:
        P('| 10 000 frames in <= 10 min | ESTIMATE only: %.0f s (M %d; part all8x3 not run) | %s |' % (
            e_s, fa['M'], 'met (estimate only)' if e_s <= GOAL_10000_S else 'not met (estimate only)'))
    else:
        P('| 10 000 frames in <= 10 min | no run (c) and no estimate | not measured |')
    if e_s is not None:
        cw.append(('goal', '10000_frames_10min_estimate', 'met', '1' if e_s <= GOAL_10000_S else '0', ''))
    P('')

    # ---- commands
    P('## Commands')
    P('')
    P('```')
    log = read(os.path.join(work, 'commands.log')) or ''
    for line in log.splitlines():
        if line.startswith('# root'):
            continue
        P(line.replace(meta.get('data', '\0'), '$GPDM_DATA_DIR'))
    P('```')
    P('')
    fails = [n for n in order + ([TENK_RUN] if TENK_RUN in runs else [])
             if runs[n].get('exit') not in (None, 0.0)]
    fails += [k for k, v in obj_meta.items() if isinstance(v, dict) and v.get('exit') not in (None, 0.0)]
    if fails:
        P('Runs that exited non-zero: %s (see their .err files in %s).' % (', '.join(fails), work))
        P('')

    with open(os.path.join(out, 'SCALE.md'), 'w') as fo:
        fo.write('\n'.join(md).rstrip() + '\n')
    with open(os.path.join(out, 'scale.csv'), 'w', newline='') as fo:
        w = csv.writer(fo)
        w.writerow(['part', 'item', 'quantity', 'value', 'unit'])
        for row in cw:
            w.writerow(row)
    print('scale_report: wrote %s and %s' % (os.path.join(out, 'SCALE.md'),
                                            os.path.join(out, 'scale.csv')))


if __name__ == '__main__':
    main()
