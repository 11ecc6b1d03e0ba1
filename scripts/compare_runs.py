#!/usr/bin/env python3
"""Usage: scripts/compare_runs.py A B [EXPECTED_DIFFERENCE ...]. Compares two compare-runs.sh output trees byte for byte, except wall-clock figures:
CSV columns named *wall*, stamps' wall_time_s, report.md's step-timing rows, JSON keys
with 'wall' and the stdout logs (timings). Checkpoints are compared tensor by tensor
(their metadata holds the config fingerprint, timings and a checksum over them). Stamps
are compared by the files they name (the content hashes cover CSVs with wall times), and
the run directories' lock files (a pid) are left out."""
import os, sys, json, re, struct
a, b = sys.argv[1], sys.argv[2]
expect = set(sys.argv[3:])
def rel_files(root):
    out = set()
    for dp, _, fs in os.walk(root):
        for f in fs:
            if f != '.naohrl.lock':
                out.add(os.path.relpath(os.path.join(dp, f), root))
    return out
fa, fb = rel_files(a), rel_files(b)
bad = []
if fa != fb:
    bad.append(f"file sets differ: only in A {sorted(fa-fb)[:10]}, only in B {sorted(fb-fa)[:10]}")
def csv_norm(t):
    lines = t.split('\n')
    hdr = lines[0].split(',')
    keep = [i for i, h in enumerate(hdr) if 'wall' not in h]
    return '\n'.join(','.join(f for i, f in enumerate(l.split(',')) if i in keep) for l in lines)
def safetensors_tensors(p):
    d = open(p, 'rb').read()
    n = struct.unpack('<Q', d[:8])[0]
    h = json.loads(d[8:8+n]); meta = h.pop('__metadata__', {})
    body = d[8+n:]
    return {k: (v['dtype'], v['shape'], body[v['data_offsets'][0]:v['data_offsets'][1]]) for k, v in h.items()}, meta
def strip_json(o):
    if isinstance(o, dict): return {k: strip_json(v) for k, v in o.items() if 'wall' not in k}
    if isinstance(o, list): return [strip_json(v) for v in o]
    return o
compared = 0
for r in sorted(fa & fb):
    pa, pb = os.path.join(a, r), os.path.join(b, r)
    da, db = open(pa, 'rb').read(), open(pb, 'rb').read()
    if da == db:
        compared += 1; continue
    da = da.replace(os.path.abspath(a).encode(), b'ROOT'); db = db.replace(os.path.abspath(b).encode(), b'ROOT')
    if da == db:
        compared += 1; continue
    if r in expect:
        print(f"differs as expected: {r}"); continue
    ok = False
    if r.endswith('.csv'):
        ok = csv_norm(da.decode()) == csv_norm(db.decode())
    elif '/stamps/' in '/' + r:
        names = lambda o: {k: (sorted(v) if k in ('outputs', 'inputs') else v) for k, v in strip_json(o).items()}
        ok = names(json.loads(da)) == names(json.loads(db))
    elif r.endswith('manifest.json'):
        ok = strip_json(json.loads(da)) == strip_json(json.loads(db))
    elif r.endswith('report.md'):
        f = lambda t: [l for l in t.decode().split('\n') if not re.match(r'^\| [a-z-]+ \| [0-9.]+ \|', l)]
        ok = f(da) == f(db)
    elif r.endswith('.stdout') or r.endswith('.stderr'):
        if r == 'train-json.stdout':
            j = lambda t: sorted(json.dumps(strip_json(json.loads(l)), sort_keys=True) for l in t.decode().split('\n') if l)
            ok = j(da) == j(db)
        else:
            f = lambda t: re.sub(rb' +', b' ', re.sub(rb'[0-9][0-9.]* ?(s|ms|min)\b', b'T', re.sub(rb'[0-9][0-9.]* [a-z]+/s', b'R', t)))
            ok = f(da) == f(db)
    elif '/checkpoint/' in r:
        ta, ma = safetensors_tensors(pa); tb, mb = safetensors_tensors(pb)
        for t in (ta, tb):
            if 'train.records' in t:
                dt, shape, raw = t['train.records']
                vals = struct.unpack(f'<{len(raw)//8}d', raw)
                t['train.records'] = [v for i, v in enumerate(vals) if i % shape[1] != 10]
        skip = ('train.fingerprint', 'naohrl.sha256')
        ok = ta == tb and strip_json({k: v for k, v in ma.items() if k not in skip}) == strip_json({k: v for k, v in mb.items() if k not in skip})
        if not ok and ta == tb:
            diffk = [k for k in set(ma) | set(mb) if ma.get(k) != mb.get(k)]
            print(f"checkpoint meta differs {r}: {diffk[:5]}")
    if ok: compared += 1
    else: bad.append(f"differs: {r}")
print(f"{compared} files equal (wall-clock figures aside), {len(bad)} problems")
for x in bad[:40]: print(x)
sys.exit(1 if bad else 0)
