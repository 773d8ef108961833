#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Function length check of the test command (scripts/check_tree.sh): no C++ function in
include/, python/src/ or examples/hosts/ is longer than 80 lines, counted from the line of the
signature's first token to the closing brace, except the ones listed in
scripts/long_functions.txt (file, function, lines), which may not grow; a listed function that
is now short must leave the list. Usage:
  python3 scripts/function_length.py [--limit=N] [--known=FILE] FILES...   (exit 1 on a finding)

The scanner is a small brace matcher, not a parser. A small brace-matching scanner: comments, strings,
character literals and raw strings are blanked first; a '{' opens a function body when the text
before it (since the last ';', '{' or '}') ends like a declarator: ')' followed by qualifiers,
a trailing return type, a requires-clause or a member-initialiser list. Lambdas and blocks inside
a function belong to it."""
import re, sys

def blank(src):
    out, i, n = [], 0, len(src)
    while i < n:
        c = src[i]
        if src.startswith('//', i):
            j = src.find('\n', i); j = n if j < 0 else j
            out.append(' ' * (j - i)); i = j
        elif src.startswith('/*', i):
            j = src.find('*/', i + 2); j = n if j < 0 else j + 2
            out.append(re.sub(r'[^\n]', ' ', src[i:j])); i = j
        elif c == 'R' and src.startswith('R"', i) and not (i and (src[i-1].isalnum() or src[i-1] == '_')):
            m = re.match(r'R"([^(\s]*)\(', src[i:])
            if m:
                end = src.find(')' + m.group(1) + '"', i)
                j = n if end < 0 else end + len(m.group(1)) + 2
                out.append('""' + re.sub(r'[^\n]', ' ', src[i+2:j])); i = j
            else:
                out.append(c); i += 1
        elif c in '"\'':
            if c == "'" and i and src[i-1].isalnum() and i + 1 < n and src[i+1].isalnum():  # digit separator 1'000
                out.append(' '); i += 1; continue
            j = i + 1
            while j < n and src[j] != c and src[j] != '\n':
                j += 2 if src[j] == '\\' else 1
            out.append(c + ' ' * (j - i - 1) + (c if j < n else '')); i = j + 1
        else:
            out.append(c); i += 1
    return ''.join(out)

CONTROL = re.compile(r'\b(if|for|while|switch|catch|do|else|return|constexpr)\s*$')
SCOPE = re.compile(r'\b(namespace|class|struct|union|enum)\b[^()]*$|\bextern\s*$|^\s*$')

def functions(src):
    text = blank(src)
    line_of = []
    ln = 1
    for ch in text:
        line_of.append(ln)
        if ch == '\n': ln += 1
    stack = []  # (kind, open_index, start_index)
    last = 0    # index after the last ';', '{', '}'
    found = []
    paren = 0
    for i, ch in enumerate(text):
        if ch in '([':
            paren += 1
            continue
        if ch in ')]':
            paren = max(0, paren - 1)
            continue
        if paren > 0 and not any(k == 'fn' for k, _, _ in stack):
            continue  # braces of default arguments / initialisers inside a declarator
        if ch == '{':
            head = text[last:i]
            in_fn = any(k == 'fn' for k, _, _ in stack)
            h = head.strip()
            kind = 'block'
            if not in_fn:
                if SCOPE.search(h) and ')' not in h.split('\n')[-1] or re.search(r'\b(namespace|class|struct|union|enum)\b', h) and not re.search(r'\)\s*(const|noexcept|override|final|->|requires|:|\s)*[^;]*$', h):
                    kind = 'scope'
                elif re.search(r'\)\s*$', h) or re.search(r'\)\s*(const|noexcept(\([^)]*\))?|override|final|mutable|&|&&|\s)*(->\s*[^{]+)?\s*$', h) or re.search(r'\)\s*(const\s*)?(noexcept\s*)?:\s*[\w:<>]+\s*[({]', h) or re.search(r'\brequires\b', h) or re.search(r'\)\s*:', h):
                    if not CONTROL.search(h.split(')')[0]) and not re.search(r'=\s*\[', h) and not re.search(r'^\s*=', h):
                        kind = 'fn'
                if kind == 'block' and re.search(r'\b(namespace|struct|class)\b', h):
                    kind = 'scope'
            start = last
            while start < i and text[start] in ' \t\n': start += 1
            stack.append((kind, i, start))
            last = i + 1
        elif ch == '}':
            if stack:
                kind, oi, start = stack.pop()
                if kind == 'fn' and not any(k == 'fn' for k, _, _ in stack):
                    name = re.sub(r'\s+', ' ', text[start:oi]).strip()
                    found.append((line_of[start], line_of[i], name))
            last = i + 1
        elif ch == ';':
            last = i + 1
    return found

def signature(name):
    """The function's name as the known-list names it: the identifier before the parameter list."""
    head = name.split('(')[0].strip()
    return head.split()[-1] if head else name

def read_known(path):
    known = {}
    if not path:
        return known
    for line in open(path, encoding='utf-8'):
        line = line.split('#')[0].strip()
        if not line:
            continue
        f, fn, n = line.split()
        known[(f, fn)] = int(n)
    return known

def main():
    args = sys.argv[1:]
    limit, known_path = 80, None
    while args and args[0].startswith('--'):
        k, _, v = args[0].partition('=')
        if k == '--limit':
            limit = int(v)
        elif k == '--known':
            known_path = v
        else:
            print(f'function_length.py: unknown option {args[0]}', file=sys.stderr)
            return 2
        args = args[1:]
    known = read_known(known_path)
    seen = set()
    bad = 0
    for p in args:
        src = open(p, encoding='utf-8').read()
        for a, b, name in functions(src):
            n = b - a + 1
            if n <= limit:
                continue
            key = (p, signature(name))
            short = name if len(name) < 100 else name[:97] + '...'
            if key in known:
                seen.add(key)
                if n <= known[key]:
                    continue
            bad += 1
            why = f'grew past its listed {known[key]}' if key in known else f'over {limit}'
            print(f'{p}:{a}: {n} lines ({why}): {short}')
    for key in sorted(set(known) - seen):
        if key[0] in args:
            bad += 1
            print(f'{key[0]}: {key[1]} is listed in {known_path} but no longer over {limit} lines: remove it')
    return 1 if bad else 0

if __name__ == '__main__':
    sys.exit(main())
