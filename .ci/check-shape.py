#!/usr/bin/env python3
"""The house rules that a reader meets first (issue 10): outside tests/, no C++ or Python file over
MAX_FILE_LINES lines and no C++ function body over MAX_FUNCTION_LINES lines; nothing in client/
includes anything from server/.

A function body is a brace block opened at namespace or class depth whose head (the text since the
previous ';', '{' or '}') has a parameter list: that covers functions, methods, constructors and
lambdas assigned at that depth. Comments, strings and character literals are blanked first.
Exit 1 with one line per breach; the limits are the issue's "about 600" and "about 80".
"""
import re
import subprocess
import sys

MAX_FILE_LINES = 600
MAX_FUNCTION_LINES = 80

CODE = re.compile(r'//[^\n]*|/\*.*?\*/|R"(\w*)\(.*?\)\1"|"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\'',
                  re.S)
SCOPE_HEAD = re.compile(r'\b(namespace|class|struct|union|enum)\b[^()]*$|extern\s+"C"\s*$', re.S)


def blank(text):
    # Keep newlines so that line numbers survive.
    return CODE.sub(lambda m: re.sub(r'[^\n]', ' ', m.group(0)), text)


def long_functions(path, text):
    code = blank(text)
    stack = []  # (kind, start offset) per open brace: 'scope', 'function' or 'block'
    head_start = 0
    out = []
    for i, c in enumerate(code):
        if c == '{':
            head = code[head_start:i]
            in_scope = all(kind == 'scope' for kind, _ in stack)
            if SCOPE_HEAD.search(head) or head.strip().endswith('='):
                kind = 'scope' if SCOPE_HEAD.search(head) else 'block'
            elif in_scope and '(' in head:
                kind = 'function'
            else:
                kind = 'block'
            stack.append((kind, i))
            head_start = i + 1
        elif c == '}':
            if stack:
                kind, start = stack.pop()
                if kind == 'function':
                    first = code.count('\n', 0, start) + 1
                    last = code.count('\n', 0, i) + 1
                    if last - first - 1 > MAX_FUNCTION_LINES:
                        name = re.findall(r'([~\w:]+)\s*\(', code[:start])
                        out.append(f'{path}:{first}: function {name[-1] if name else "?"} has '
                                   f'{last - first - 1} lines (at most {MAX_FUNCTION_LINES})')
            head_start = i + 1
        elif c == ';':
            head_start = i + 1
    return out


def main():
    files = subprocess.run(['git', 'ls-files', '*.h', '*.cc', '*.py'], check=True,
                           capture_output=True, text=True).stdout.split()
    breaches = []
    for path in files:
        if path.startswith('tests/'):
            continue
        with open(path, encoding='utf-8') as f:
            text = f.read()
        lines = text.count('\n')
        if lines > MAX_FILE_LINES:
            breaches.append(f'{path}: {lines} lines (at most {MAX_FILE_LINES})')
        if path.endswith(('.h', '.cc')):
            breaches += long_functions(path, text)
            if path.startswith('client/'):
                for n, line in enumerate(text.splitlines(), 1):
                    if re.match(r'\s*#\s*include\s*"(server|service)/', line):
                        breaches.append(f'{path}:{n}: client/ includes from server/')
    for b in breaches:
        print(b)
    return 1 if breaches else 0


if __name__ == '__main__':
    sys.exit(main())
