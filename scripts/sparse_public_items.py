import os, re, sys
root = sys.argv[1]
out = []
for dp, dn, fn in os.walk(root):
    for f in fn:
        if not f.endswith('.html'): continue
        rel = os.path.relpath(os.path.join(dp, f), root)
        mod = os.path.dirname(rel)
        base = 'isam::sparse' + ('::' + mod.replace('/', '::') if mod else '')
        if f == 'index.html':
            if mod: out.append((base, 'module'))
            continue
        if 'http-equiv="refresh"' in open(os.path.join(dp, f)).read(): continue  # redirect stub of a re-export
        kind, name = f[:-5].split('.', 1)
        path = base + '::' + name
        out.append((path, kind))
        html = open(os.path.join(dp, f)).read()
        for m in re.finditer(r'id="structfield\.([A-Za-z_0-9]+)"', html):
            out.append((path + '.' + m.group(1), 'field'))
        # inherent methods: between implementations-list and the trait implementations
        s = html.find('id="implementations-list"')
        if s >= 0:
            e = min([x for x in (html.find('id="trait-implementations"', s), html.find('id="synthetic-implementations"', s), html.find('id="blanket-implementations"', s)) if x >= 0] or [len(html)])
            for m in re.finditer(r'id="(method|associatedconstant)\.([A-Za-z_0-9]+)"', html[s:e]):
                out.append((path + '::' + m.group(2), 'method' if m.group(1) == 'method' else 'assoc const'))
out.sort()
for p, k in out: print(f'- `{p}` ({k})')
print(f'\ntotal: {len(out)}')
