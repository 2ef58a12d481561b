//! The workspace's shape (issue 30), checked from the source text of every crate (the root
//! package's `src/` and each `crates/*/src/`):
//!
//! - no import cycle between the modules of a crate (`crate::` use-graph below);
//! - no source file above 900 lines before its tests, except the ones docs/architecture.md
//!   names, with a reason, in its section headed "Files above 900 lines";
//! - the root package (`src/`, the command line) under 1 000 non-test lines, no file of it above
//!   500, and no threads or estimation in `src/cmd`.
//!
//! **The use-graph.** Each crate's modules come from its `mod` declarations, starting at
//! `lib.rs` / `main.rs` (`a.rs` or `a/mod.rs` is `a`, `a/b.rs` is `a::b`, `#[path]` honoured,
//! inline `mod name { … }` blocks too); `#[cfg(test)]` items, `#[test]` functions and
//! `mod tests` are not part of it. The source is tokenised first, so comments (nested, doc) and
//! string, raw-string and char literals name nothing. Every path that starts with `crate::`,
//! `super::` or `self::` — or with a child module's name, or a name its module imports — in a
//! `use` tree (groups, nested groups, `as`, `*`) or in the code is resolved: from its start
//! module it walks into child modules while the segments name modules; the next segment is an
//! item of the module reached, and if that module only imports the name (`use`, `pub use`,
//! `pub(crate) use`, renamed, grouped or by a glob) the import is followed, recursively, to
//! where the item is defined. The reference is an edge from its module to the defining module,
//! unless they are the same, or the defining module is the crate root (a crate's error type
//! there is everybody's). A `pub use` (any visibility) is a re-export, not an edge; a `mod x;`
//! declaration is no edge either. A cycle is reported as `crate: a -> b -> a`, each edge with a
//! file:line that makes it.
//!
//! **Lines.** A file's tests start at the first `#[cfg(test)]` line that opens an inline module
//! (`#[cfg(test)] mod tests { … }`); a file declared as `#[cfg(test)] mod x;` is all test. The
//! 900-line rule counts every line before the tests; the root package's counts are of the lines
//! before the tests that hold code: blank lines and lines of comments only are not counted.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::fs;
use std::path::{Path, PathBuf};

// ---------------------------------------------------------------------------------------------
// Tokens

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Ident(String),
    /// `::`
    PathSep,
    Punct(char),
    /// A string literal's value (raw, without escapes resolved).
    Str(String),
    /// A char, byte, number or lifetime: names nothing.
    Other,
}

#[derive(Clone, Debug)]
struct Token {
    tok: Tok,
    /// 1-based first and last line.
    line: usize,
    end_line: usize,
}

impl Token {
    fn ident(&self) -> Option<&str> {
        match &self.tok {
            Tok::Ident(s) => Some(s),
            _ => None,
        }
    }
    fn is_ident(&self, s: &str) -> bool {
        self.ident() == Some(s)
    }
    fn is_punct(&self, c: char) -> bool {
        self.tok == Tok::Punct(c)
    }
}

fn is_ident_start(c: char) -> bool {
    c == '_' || c.is_alphabetic()
}

fn is_ident_char(c: char) -> bool {
    c == '_' || c.is_alphanumeric()
}

/// Rust source → tokens; comments dropped, literals made opaque.
fn tokenize(src: &str) -> Vec<Token> {
    let c: Vec<char> = src.chars().collect();
    let n = c.len();
    let at = |i: usize| if i < n { c[i] } else { '\0' };
    let mut out = Vec::new();
    let mut i = 0;
    let mut line = 1;
    // Advances over c[from..to], counting lines.
    let count = |from: usize, to: usize, line: &mut usize| {
        *line += c[from..to.min(n)].iter().filter(|&&x| x == '\n').count();
    };
    while i < n {
        let ch = c[i];
        let start = i;
        let start_line = line;
        let mut tok = None;
        if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && at(i + 1) == '/' {
            while i < n && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            while i < n {
                if c[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if let Some(len) = raw_string_prefix(&c, i) {
            // r"…", r#"…"#, br#"…"#, cr"…"
            let mut j = i + len;
            let mut hashes = 0;
            while at(j) == '#' {
                hashes += 1;
                j += 1;
            }
            j += 1; // the opening quote
            let body = j;
            loop {
                if j >= n {
                    break;
                }
                if c[j] == '"' && (1..=hashes).all(|k| at(j + k) == '#') {
                    break;
                }
                j += 1;
            }
            tok = Some(Tok::Str(c[body..j.min(n)].iter().collect()));
            i = (j + 1 + hashes).min(n);
        } else if ch == '"' || ((ch == 'b' || ch == 'c') && at(i + 1) == '"') {
            let mut j = if ch == '"' { i + 1 } else { i + 2 };
            let body = j;
            while j < n && c[j] != '"' {
                if c[j] == '\\' {
                    j += 1;
                }
                j += 1;
            }
            tok = Some(Tok::Str(c[body..j.min(n)].iter().collect()));
            i = (j + 1).min(n);
        } else if ch == '\'' || (ch == 'b' && at(i + 1) == '\'') {
            let q = if ch == '\'' { i } else { i + 1 };
            if at(q + 1) == '\\' {
                // An escaped char: up to the closing quote.
                let mut j = q + 3;
                while j < n && c[j] != '\'' {
                    j += 1;
                }
                i = (j + 1).min(n);
            } else if at(q + 2) == '\'' {
                i = q + 3; // 'x'
            } else {
                // A lifetime or a label: 'a
                i = q + 1;
                while i < n && is_ident_char(c[i]) {
                    i += 1;
                }
            }
            tok = Some(Tok::Other);
        } else if ch == 'r' && at(i + 1) == '#' && is_ident_start(at(i + 2)) {
            // A raw identifier: r#type
            let mut j = i + 2;
            while j < n && is_ident_char(c[j]) {
                j += 1;
            }
            tok = Some(Tok::Ident(c[i + 2..j].iter().collect()));
            i = j;
        } else if ch.is_ascii_digit() {
            while i < n && (is_ident_char(c[i]) || (c[i] == '.' && at(i + 1).is_ascii_digit())) {
                i += 1;
            }
            tok = Some(Tok::Other);
        } else if is_ident_start(ch) {
            while i < n && is_ident_char(c[i]) {
                i += 1;
            }
            tok = Some(Tok::Ident(c[start..i].iter().collect()));
        } else if ch == ':' && at(i + 1) == ':' {
            i += 2;
            tok = Some(Tok::PathSep);
        } else {
            i += 1;
            tok = Some(Tok::Punct(ch));
        }
        count(start, i, &mut line);
        if let Some(tok) = tok {
            out.push(Token {
                tok,
                line: start_line,
                end_line: line,
            });
        }
    }
    out
}

/// The length of a raw string's prefix (`r`, `br`, `cr`) if one starts at `i`.
fn raw_string_prefix(c: &[char], i: usize) -> Option<usize> {
    let at = |k: usize| c.get(k).copied().unwrap_or('\0');
    if i > 0 && is_ident_char(c[i - 1]) {
        return None;
    }
    let len = match (at(i), at(i + 1)) {
        ('r', _) => 1,
        ('b' | 'c', 'r') => 2,
        _ => return None,
    };
    let mut j = i + len;
    while at(j) == '#' {
        j += 1;
    }
    (at(j) == '"').then_some(len)
}

/// For each opening bracket, the index of its closing one (brackets of all three kinds).
fn matching(tokens: &[Token]) -> Vec<usize> {
    let mut close = vec![usize::MAX; tokens.len()];
    let mut stack = Vec::new();
    for (i, t) in tokens.iter().enumerate() {
        match t.tok {
            Tok::Punct('{' | '(' | '[') => stack.push(i),
            Tok::Punct('}' | ')' | ']') => {
                if let Some(o) = stack.pop() {
                    close[o] = i;
                }
            }
            _ => {}
        }
    }
    for o in stack {
        close[o] = tokens.len();
    }
    close
}

// ---------------------------------------------------------------------------------------------
// Modules

/// One `use` leaf: the path as written, the name it binds (`None`: a glob or `as _`).
#[derive(Clone, Debug)]
struct Import {
    path: Vec<String>,
    name: Option<String>,
    glob: bool,
}

/// A path in a module's code or in a non-`pub` `use`.
#[derive(Clone, Debug)]
struct Ref {
    path: Vec<String>,
    line: usize,
}

#[derive(Debug, Default)]
struct Module {
    name: String,
    parent: Option<usize>,
    children: BTreeMap<String, usize>,
    file: PathBuf,
    /// Items defined at the module's top level (fn, struct, enum, trait, type, const, …).
    defined: BTreeSet<String>,
    /// The module's top-level imports.
    imports: Vec<Import>,
    refs: Vec<Ref>,
}

/// A crate's module tree.
#[derive(Debug, Default)]
struct Crate {
    name: String,
    modules: Vec<Module>,
    /// Files loaded as `#[cfg(test)] mod x;`: all test.
    test_files: BTreeSet<PathBuf>,
}

/// What a path resolves to: a module, or an item defined in a module.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Target {
    Module(usize),
    Item(usize),
}

impl Target {
    fn module(self) -> usize {
        match self {
            Target::Module(m) | Target::Item(m) => m,
        }
    }
}

/// Where a module's files are: `dir` holds its children's files (`a/` for `a.rs`).
struct Place {
    dir: PathBuf,
}

impl Crate {
    fn path_of(&self, m: usize) -> String {
        let mut names = Vec::new();
        let mut at = Some(m);
        while let Some(i) = at {
            if self.modules[i].parent.is_some() {
                names.push(self.modules[i].name.clone());
            }
            at = self.modules[i].parent;
        }
        if names.is_empty() {
            return "crate".into();
        }
        names.reverse();
        names.join("::")
    }

    /// Loads the module in `file`, a child of `parent` named `name`.
    fn load_file(
        &mut self,
        file: &Path,
        name: &str,
        parent: Option<usize>,
        mod_rs: bool,
    ) -> Result<usize, String> {
        let src = fs::read_to_string(file).map_err(|e| format!("{}: {e}", file.display()))?;
        let tokens = tokenize(&src);
        let close = matching(&tokens);
        let id = self.new_module(name, parent, file);
        let stem_dir = file.parent().unwrap_or(Path::new("")).to_path_buf();
        let dir = if mod_rs {
            stem_dir.clone()
        } else {
            let stem = file.file_stem().unwrap().to_string_lossy().into_owned();
            stem_dir.join(stem)
        };
        let place = Place { dir };
        self.scan(&tokens, &close, 0, tokens.len(), id, &place, &stem_dir)?;
        Ok(id)
    }

    fn new_module(&mut self, name: &str, parent: Option<usize>, file: &Path) -> usize {
        let id = self.modules.len();
        self.modules.push(Module {
            name: name.into(),
            parent,
            file: file.to_path_buf(),
            ..Module::default()
        });
        if let Some(p) = parent {
            self.modules[p].children.insert(name.into(), id);
        }
        id
    }

    /// Scans tokens[from..to], the body of module `m`. `place.dir` is where its children's
    /// files are; `attr_dir` is what a `#[path]` is relative to.
    #[allow(clippy::too_many_arguments)]
    fn scan(
        &mut self,
        t: &[Token],
        close: &[usize],
        from: usize,
        to: usize,
        m: usize,
        place: &Place,
        attr_dir: &Path,
    ) -> Result<(), String> {
        let mut i = from;
        let mut depth = 0usize; // braces within the module's body
        let mut test = false; // the attributes before the next item make it test code
        let mut path_attr: Option<String> = None;
        while i < to {
            let tk = &t[i];
            // Attributes.
            if tk.is_punct('#') {
                let mut j = i + 1;
                let inner = j < to && t[j].is_punct('!');
                if inner {
                    j += 1;
                }
                if j < to && t[j].is_punct('[') {
                    let end = close[j].min(to);
                    let body = &t[j + 1..end];
                    if !inner {
                        if is_test_attr(body) {
                            test = true;
                        }
                        if body.first().is_some_and(|b| b.is_ident("path")) {
                            if let Some(Tok::Str(p)) = body.get(2).map(|b| &b.tok) {
                                path_attr = Some(p.clone());
                            }
                        }
                    }
                    i = end + 1;
                    continue;
                }
            }
            if test {
                // Skip the item: to its `;` or the end of its first `{ … }` block.
                let mut j = i;
                while j < to {
                    if t[j].is_punct(';') {
                        break;
                    }
                    if t[j].is_punct('{') {
                        j = close[j];
                        break;
                    }
                    if t[j].is_punct('(') || t[j].is_punct('[') {
                        j = close[j];
                    }
                    j += 1;
                }
                // `#[cfg(test)] mod x;`: the file is all test.
                if let Some(k) = (i..j.min(to)).find(|&k| t[k].is_ident("mod")) {
                    if let Some(name) = t.get(k + 1).and_then(Token::ident) {
                        if t.get(k + 2).is_some_and(|x| x.is_punct(';')) {
                            if let Some(f) = self.mod_file(place, attr_dir, name, &path_attr) {
                                self.test_files.insert(f);
                            }
                        }
                    }
                }
                test = false;
                path_attr = None;
                i = j + 1;
                continue;
            }
            match &tk.tok {
                Tok::Punct('{') => depth += 1,
                Tok::Punct('}') => depth = depth.saturating_sub(1),
                Tok::Ident(kw) if kw == "mod" => {
                    if let Some(name) = t.get(i + 1).and_then(Token::ident) {
                        let name = name.to_string();
                        let next = t.get(i + 2);
                        if name == "tests" {
                            // Not part of the graph, whatever its attributes.
                            i = match next {
                                Some(x) if x.is_punct('{') => close[i + 2] + 1,
                                _ => i + 3,
                            };
                            path_attr = None;
                            continue;
                        }
                        if next.is_some_and(|x| x.is_punct(';')) {
                            let file = self
                                .mod_file(place, attr_dir, &name, &path_attr)
                                .ok_or_else(|| {
                                    format!(
                                        "{}: no file for `mod {name};`",
                                        self.modules[m].file.display()
                                    )
                                })?;
                            let mod_rs = path_attr.is_some()
                                || file.file_name().is_some_and(|f| f == "mod.rs");
                            self.load_file(&file, &name, Some(m), mod_rs)?;
                            path_attr = None;
                            i += 3;
                            continue;
                        }
                        if next.is_some_and(|x| x.is_punct('{')) {
                            let open = i + 2;
                            let file = self.modules[m].file.clone();
                            let id = self.new_module(&name, Some(m), &file);
                            let child = Place {
                                dir: match &path_attr {
                                    Some(p) => attr_dir.join(p),
                                    None => place.dir.join(&name),
                                },
                            };
                            let child_attr = child.dir.clone();
                            self.scan(t, close, open + 1, close[open], id, &child, &child_attr)?;
                            path_attr = None;
                            i = close[open] + 1;
                            continue;
                        }
                    }
                }
                Tok::Ident(kw) if kw == "use" => {
                    let public = is_pub_before(t, from, i);
                    let mut leaves = Vec::new();
                    let mut j = i + 1;
                    if j < to && t[j].tok == Tok::PathSep {
                        j += 1; // `use ::std::…`: an extern crate
                    }
                    let end = parse_use_tree(t, j, &[], &mut leaves);
                    for (imp, line) in leaves {
                        if !public {
                            self.modules[m].refs.push(Ref {
                                path: imp.path.clone(),
                                line,
                            });
                        }
                        if depth == 0 {
                            self.modules[m].imports.push(imp);
                        }
                    }
                    i = end + 1;
                    continue;
                }
                Tok::Ident(kw)
                    if depth == 0
                        && matches!(
                            kw.as_str(),
                            "fn" | "struct"
                                | "enum"
                                | "trait"
                                | "type"
                                | "const"
                                | "static"
                                | "union"
                        ) =>
                {
                    if let Some(name) = t.get(i + 1).and_then(Token::ident) {
                        if name != "_" && name != "fn" && name != "mut" {
                            self.modules[m].defined.insert(name.to_string());
                        }
                    }
                }
                Tok::Ident(kw) if kw == "macro_rules" => {
                    if let Some(name) = t.get(i + 2).and_then(Token::ident) {
                        self.modules[m].defined.insert(name.to_string());
                    }
                }
                Tok::Ident(_) => {
                    let starts = i == 0 || {
                        let p = &t[i - 1];
                        p.tok != Tok::PathSep && !p.is_ident("in") && !p.is_punct('$')
                    };
                    if starts && t.get(i + 1).is_some_and(|x| x.tok == Tok::PathSep) {
                        let mut path = Vec::new();
                        let mut j = i;
                        while let Some(s) = t.get(j).and_then(Token::ident) {
                            path.push(s.to_string());
                            if t.get(j + 1).is_some_and(|x| x.tok == Tok::PathSep) {
                                j += 2;
                            } else {
                                break;
                            }
                        }
                        self.modules[m].refs.push(Ref {
                            path,
                            line: tk.line,
                        });
                        i = j + 1;
                        path_attr = None;
                        continue;
                    }
                }
                _ => {}
            }
            let keeps =
                tk.ident().is_some_and(is_item_prefix) || tk.is_punct('(') || tk.is_punct(')');
            if !keeps {
                path_attr = None;
            }
            i += 1;
        }
        Ok(())
    }

    /// The file of `mod name;` declared in a module whose children live in `place.dir`.
    fn mod_file(
        &self,
        place: &Place,
        attr_dir: &Path,
        name: &str,
        path_attr: &Option<String>,
    ) -> Option<PathBuf> {
        if let Some(p) = path_attr {
            return Some(attr_dir.join(p));
        }
        let a = place.dir.join(format!("{name}.rs"));
        let b = place.dir.join(name).join("mod.rs");
        [a, b].into_iter().find(|f| f.is_file())
    }

    /// A top-level name of module `m`: a child module, an item, or an import followed to
    /// where it is defined.
    fn lookup(&self, m: usize, name: &str, depth: u32) -> Option<Target> {
        if depth > 40 {
            return None;
        }
        let module = &self.modules[m];
        if let Some(&c) = module.children.get(name) {
            return Some(Target::Module(c));
        }
        if module.defined.contains(name) {
            return Some(Target::Item(m));
        }
        for imp in &module.imports {
            if imp.name.as_deref() == Some(name) {
                return self.resolve(m, &imp.path, depth + 1);
            }
        }
        for imp in module.imports.iter().filter(|i| i.glob) {
            if let Some(Target::Module(g)) = self.resolve(m, &imp.path, depth + 1) {
                if g != m {
                    if let Some(found) = self.lookup(g, name, depth + 1) {
                        return Some(found);
                    }
                }
            }
        }
        None
    }

    /// Resolves a path used in module `from`; `None`: outside the crate (or unknown).
    fn resolve(&self, from: usize, path: &[String], depth: u32) -> Option<Target> {
        if depth > 40 || path.is_empty() {
            return None;
        }
        let mut m = from;
        let mut rest = path;
        let anchored = matches!(path[0].as_str(), "crate" | "self" | "super");
        if path[0] == "crate" {
            m = 0;
            rest = &path[1..];
        }
        let mut first = true;
        while let Some((seg, tail)) = rest.split_first() {
            match seg.as_str() {
                "self" if first => {}
                "super" => m = self.modules[m].parent?,
                _ => {
                    let found = self.lookup(m, seg, depth + 1);
                    match found {
                        Some(Target::Module(c)) => m = c,
                        Some(item) => return Some(item),
                        // A name not seen (made by a macro, say) in a module named by a path.
                        None if anchored || !first => return Some(Target::Item(m)),
                        None => return None,
                    }
                }
            }
            first = false;
            rest = tail;
        }
        Some(Target::Module(m))
    }

    /// Edges `from → to` with one place that makes each.
    fn edges(&self) -> BTreeMap<(usize, usize), (PathBuf, usize)> {
        let mut edges = BTreeMap::new();
        for (r, module) in self.modules.iter().enumerate() {
            for reference in &module.refs {
                if let Some(target) = self.resolve(r, &reference.path, 0) {
                    let d = target.module();
                    if d != r && d != 0 {
                        edges
                            .entry((r, d))
                            .or_insert_with(|| (module.file.clone(), reference.line));
                    }
                }
            }
        }
        edges
    }
}

/// A keyword that may stand between an item's attributes and its `mod`.
fn is_item_prefix(s: &str) -> bool {
    matches!(s, "pub" | "crate" | "super" | "self" | "in" | "unsafe")
}

/// `#[cfg(test)]`, `#[cfg(all(test, …))]`, `#[test]`: the item is test code.
fn is_test_attr(body: &[Token]) -> bool {
    match body.first().and_then(Token::ident) {
        Some("test") => body.len() == 1,
        Some("cfg") => {
            body.iter().any(|t| t.is_ident("test")) && !body.iter().any(|t| t.is_ident("not"))
        }
        _ => false,
    }
}

/// Whether the `use` at `i` is `pub`, `pub(crate)`, `pub(super)`, `pub(in …)`.
fn is_pub_before(t: &[Token], from: usize, i: usize) -> bool {
    if i == from {
        return false;
    }
    let p = &t[i - 1];
    if p.is_ident("pub") {
        return true;
    }
    if p.is_punct(')') {
        // Back to the matching `(`, then `pub`.
        let mut k = i - 1;
        while k > from && !t[k].is_punct('(') {
            k -= 1;
        }
        return k > from && t[k - 1].is_ident("pub");
    }
    false
}

/// A `use` leaf at `line`.
fn leaf(path: Vec<String>, name: Option<String>, glob: bool, line: usize) -> (Import, usize) {
    (Import { path, name, glob }, line)
}

/// Parses a use tree at `i` under `prefix`; its leaves with their lines. Returns the index of
/// the token that ends it (`;` at the top level).
fn parse_use_tree(
    t: &[Token],
    mut i: usize,
    prefix: &[String],
    leaves: &mut Vec<(Import, usize)>,
) -> usize {
    let mut path = prefix.to_vec();
    let mut line = t.get(i).map_or(0, |x| x.line);
    loop {
        let Some(tk) = t.get(i) else { return i };
        match &tk.tok {
            Tok::Ident(s) if s == "as" => {
                let alias = t.get(i + 1).and_then(Token::ident).map(String::from);
                let name = alias.filter(|a| a != "_");
                leaves.push(leaf(path, name, false, line));
                return i + 2;
            }
            Tok::Ident(s) => {
                if s == "self" && !path.is_empty() {
                    // `a::{self}`: the module a
                } else {
                    path.push(s.clone());
                }
                line = tk.line;
                i += 1;
            }
            Tok::PathSep => i += 1,
            Tok::Punct('*') => {
                leaves.push(leaf(path, None, true, tk.line));
                return i + 1;
            }
            Tok::Punct('{') => {
                i += 1;
                loop {
                    match t.get(i) {
                        None => return i,
                        Some(x) if x.is_punct('}') => {
                            i += 1;
                            break;
                        }
                        Some(x) if x.is_punct(',') => i += 1,
                        Some(_) => i = parse_use_tree(t, i, &path, leaves),
                    }
                }
                // After a group: `,` `}` or `;` ends this tree.
                return i;
            }
            _ => {
                // `,` `}` `;`: the end of a simple path.
                if !path.is_empty() {
                    let name = path.last().cloned().filter(|n| n != "self");
                    leaves.push(leaf(path, name, false, line));
                }
                return i;
            }
        }
    }
}

/// The crates of the workspace at `root`: the root package and each `crates/*`. Each crate
/// root (`lib.rs`, `main.rs`, `bin/*.rs`) is a crate of its own.
fn crates(root: &Path) -> Result<Vec<Crate>, String> {
    let mut dirs = vec![("dgkf".to_string(), root.join("src"))];
    if let Ok(entries) = fs::read_dir(root.join("crates")) {
        let mut more: Vec<_> = entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|p| p.join("src").is_dir())
            .collect();
        more.sort();
        for p in more {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            dirs.push((format!("crates/{name}"), p.join("src")));
        }
    }
    let mut out = Vec::new();
    for (name, src) in dirs {
        let mut roots: Vec<(String, PathBuf)> = ["lib.rs", "main.rs"]
            .iter()
            .map(|f| (name.clone(), src.join(f)))
            .filter(|(_, f)| f.is_file())
            .collect();
        if let Ok(entries) = fs::read_dir(src.join("bin")) {
            let mut bins: Vec<_> = entries.filter_map(Result::ok).map(|e| e.path()).collect();
            bins.sort();
            for b in bins
                .into_iter()
                .filter(|b| b.extension().is_some_and(|e| e == "rs"))
            {
                let stem = b.file_stem().unwrap().to_string_lossy().into_owned();
                roots.push((format!("{name} (bin {stem})"), b));
            }
        }
        if roots.len() == 2 && roots[0].1.ends_with("lib.rs") && roots[1].1.ends_with("main.rs") {
            roots[1].0 = format!("{name} (main.rs)");
        }
        for (crate_name, file) in roots {
            let mut c = Crate {
                name: crate_name,
                ..Crate::default()
            };
            c.load_file(&file, "crate", None, true)?;
            out.push(c);
        }
    }
    Ok(out)
}

/// The import cycles of every crate of the workspace at `root`, one message each.
fn import_cycles(root: &Path) -> Result<Vec<String>, String> {
    let mut messages = Vec::new();
    for c in crates(root)? {
        messages.extend(crate_cycles(&c, root));
    }
    Ok(messages)
}

/// A crate's cycles: for each edge that lies on one, the shortest cycle through it.
fn crate_cycles(c: &Crate, root: &Path) -> Vec<String> {
    let edges = c.edges();
    let n = c.modules.len();
    let mut next: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &(a, b) in edges.keys() {
        next[a].push(b);
    }
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for &(a, b) in edges.keys() {
        // The shortest path b → a closes a cycle through a → b.
        let Some(path) = shortest_path(&next, b, a) else {
            continue;
        };
        let mut cycle = vec![a];
        cycle.extend(path);
        cycle.pop(); // a again
        let k = (0..cycle.len()).min_by_key(|&k| cycle[k]).unwrap();
        cycle.rotate_left(k);
        if !seen.insert(cycle.clone()) {
            continue;
        }
        let mut closed = cycle.clone();
        closed.push(cycle[0]);
        let names: Vec<String> = closed.iter().map(|&m| c.path_of(m)).collect();
        let mut msg = format!("{}: {}", c.name, names.join(" -> "));
        for w in closed.windows(2) {
            let (file, line) = &edges[&(w[0], w[1])];
            let file = file.strip_prefix(root).unwrap_or(file);
            msg.push_str(&format!(
                "\n    {} -> {}: {}:{line}",
                c.path_of(w[0]),
                c.path_of(w[1]),
                file.display()
            ));
        }
        out.push(msg);
    }
    out
}

/// The shortest path from `a` to `b` (both ends included).
fn shortest_path(next: &[Vec<usize>], a: usize, b: usize) -> Option<Vec<usize>> {
    let mut prev = vec![usize::MAX; next.len()];
    let mut queue = VecDeque::from([a]);
    prev[a] = a;
    while let Some(u) = queue.pop_front() {
        if u == b {
            let mut path = vec![b];
            let mut at = b;
            while at != a {
                at = prev[at];
                path.push(at);
            }
            path.reverse();
            return Some(path);
        }
        for &v in &next[u] {
            if prev[v] == usize::MAX {
                prev[v] = u;
                queue.push_back(v);
            }
        }
    }
    None
}

// ---------------------------------------------------------------------------------------------
// Lines

/// Every `.rs` file under `dir`, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = fs::read_dir(&d) else {
            continue;
        };
        for e in entries.filter_map(Result::ok) {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The source directories: the root package's `src/` and each `crates/*/src`.
fn source_dirs(root: &Path) -> Vec<PathBuf> {
    let mut dirs = vec![root.join("src")];
    if let Ok(entries) = fs::read_dir(root.join("crates")) {
        let mut more: Vec<_> = entries
            .filter_map(Result::ok)
            .map(|e| e.path().join("src"))
            .filter(|p| p.is_dir())
            .collect();
        more.sort();
        dirs.extend(more);
    }
    dirs
}

/// The files that are all test (`#[cfg(test)] mod x;`) in the crates at `root`.
fn test_files(root: &Path) -> Result<BTreeSet<PathBuf>, String> {
    Ok(crates(root)?
        .into_iter()
        .flat_map(|c| c.test_files)
        .collect())
}

/// A file's code lines before its tests: (all lines, lines holding code).
fn lines_before_tests(src: &str) -> (usize, usize) {
    let tokens = tokenize(src);
    let close = matching(&tokens);
    // The first `#[cfg(test)]` whose item is an inline module.
    let mut end_line = usize::MAX;
    let mut i = 0;
    while i < tokens.len() {
        if tokens[i].is_punct('#') && tokens.get(i + 1).is_some_and(|t| t.is_punct('[')) {
            let end = close[i + 1];
            let body = &tokens[i + 2..end.min(tokens.len())];
            if is_test_attr(body) {
                // Past further attributes and `pub`s to the item.
                let mut j = end + 1;
                while j < tokens.len() {
                    if tokens[j].is_punct('#') && tokens.get(j + 1).is_some_and(|t| t.is_punct('['))
                    {
                        j = close[j + 1] + 1;
                    } else if tokens[j].ident().is_some_and(is_item_prefix)
                        || tokens[j].is_punct('(')
                        || tokens[j].is_punct(')')
                    {
                        j += 1;
                    } else {
                        break;
                    }
                }
                let is_inline_mod = tokens.get(j).is_some_and(|t| t.is_ident("mod"))
                    && tokens.get(j + 2).is_some_and(|t| t.is_punct('{'));
                if is_inline_mod {
                    end_line = tokens[i].line;
                    break;
                }
            }
            i = end + 1;
            continue;
        }
        i += 1;
    }
    let all = src.lines().count().min(end_line.saturating_sub(1));
    let mut code = BTreeSet::new();
    for t in tokens.iter().take_while(|t| t.line < end_line) {
        code.extend(t.line..=t.end_line);
    }
    (all, code.len())
}

/// The files docs/architecture.md excuses, from the bullets (`- \`path\` — reason`) of its
/// section headed "Files above 900 lines".
fn excused(doc: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut inside = false;
    for line in doc.lines() {
        if line.starts_with('#') {
            inside = line.contains("Files above 900 lines");
            continue;
        }
        if !inside {
            continue;
        }
        let Some(rest) = line.trim_start().strip_prefix("- `") else {
            continue;
        };
        if let Some((path, reason)) = rest.split_once('`') {
            let reason = reason.trim().trim_start_matches(['—', '-', ':']).trim();
            if !reason.is_empty() {
                out.insert(path.to_string(), reason.to_string());
            }
        }
    }
    out
}

/// Files above 900 lines before their tests and not excused, one message each.
fn oversize_files(root: &Path) -> Result<Vec<String>, String> {
    let doc = fs::read_to_string(root.join("docs/architecture.md")).unwrap_or_default();
    let excused = excused(&doc);
    let tests = test_files(root)?;
    let mut out = Vec::new();
    for dir in source_dirs(root) {
        for f in rust_files(&dir) {
            if tests.contains(&f) {
                continue;
            }
            let src = fs::read_to_string(&f).map_err(|e| format!("{}: {e}", f.display()))?;
            let (lines, _) = lines_before_tests(&src);
            let rel = f
                .strip_prefix(root)
                .unwrap_or(&f)
                .to_string_lossy()
                .into_owned();
            if lines > 900 && !excused.contains_key(&rel) {
                out.push(format!("{rel}: {lines} lines before its tests"));
            }
        }
    }
    Ok(out)
}

/// The root package's problems: its `src/` at 1 000 code lines or more, or a file of it above
/// 500 (code lines before the tests, see the top of this file).
fn root_package_size(root: &Path) -> Result<(usize, Vec<String>), String> {
    let tests = test_files(root)?;
    let mut total = 0;
    let mut out = Vec::new();
    for f in rust_files(&root.join("src")) {
        if tests.contains(&f) {
            continue;
        }
        let src = fs::read_to_string(&f).map_err(|e| format!("{}: {e}", f.display()))?;
        let (_, code) = lines_before_tests(&src);
        total += code;
        if code > 500 {
            let rel = f.strip_prefix(root).unwrap_or(&f).display().to_string();
            out.push(format!("{rel}: {code} code lines (at most 500)"));
        }
    }
    if total >= 1000 {
        out.insert(0, format!("src/: {total} code lines (under 1 000)"));
    }
    Ok((total, out))
}

/// Threads (`std::thread`, `thread::scope`, `spawn(`) or estimation (`dgkf_filter`,
/// `dgkf_nav`) in `src/cmd`, outside its tests: one message each.
fn threads_or_estimation_in_cmd(root: &Path) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    for f in rust_files(&root.join("src/cmd")) {
        let src = fs::read_to_string(&f).map_err(|e| format!("{}: {e}", f.display()))?;
        let (all, _) = lines_before_tests(&src);
        let t = tokenize(&src);
        let rel = f.strip_prefix(root).unwrap_or(&f).display().to_string();
        for (i, tk) in t.iter().enumerate().filter(|(_, tk)| tk.line <= all) {
            let sep_then = |k: usize, s: &str| {
                t.get(k).is_some_and(|x| x.tok == Tok::PathSep)
                    && t.get(k + 1).is_some_and(|x| x.is_ident(s))
            };
            let what = if tk.is_ident("std") && sep_then(i + 1, "thread") {
                Some("std::thread")
            } else if tk.is_ident("thread") && sep_then(i + 1, "scope") {
                Some("thread::scope")
            } else if tk.is_ident("spawn") && t.get(i + 1).is_some_and(|x| x.is_punct('(')) {
                Some("spawn(")
            } else if tk.is_ident("dgkf_filter") || tk.is_ident("dgkf_nav") {
                Some("estimation")
            } else {
                None
            };
            if let Some(what) = what {
                out.push(format!("{rel}:{}: {what}", tk.line));
            }
        }
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// The workspace

fn workspace() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn no_import_cycle_in_any_crate() {
    let cycles = import_cycles(&workspace()).unwrap();
    assert!(
        cycles.is_empty(),
        "import cycles between modules (each edge with a line that makes it):\n{}",
        cycles.join("\n")
    );
}

#[test]
fn no_source_file_above_900_lines_before_its_tests() {
    let files = oversize_files(&workspace()).unwrap();
    assert!(
        files.is_empty(),
        "files above 900 lines before their tests, not named in docs/architecture.md's \
         \"Files above 900 lines\":\n{}",
        files.join("\n")
    );
}

#[test]
fn the_root_package_is_small() {
    let (_, problems) = root_package_size(&workspace()).unwrap();
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn no_threads_or_estimation_in_src_cmd() {
    let found = threads_or_estimation_in_cmd(&workspace()).unwrap();
    assert!(
        found.is_empty(),
        "src/cmd runs commands; threads and estimation belong in the crates:\n{}",
        found.join("\n")
    );
}

// ---------------------------------------------------------------------------------------------
// The checks' own tests, on small trees

/// A workspace in a temporary folder with `files` (path, text).
fn tree(files: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for (path, text) in files {
        let p = dir.path().join(path);
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        fs::write(p, text).unwrap();
    }
    dir
}

fn cycles_of(files: &[(&str, &str)]) -> Vec<String> {
    let dir = tree(files);
    import_cycles(dir.path()).unwrap()
}

#[test]
fn a_plain_cycle_is_found_with_its_lines() {
    let cycles = cycles_of(&[
        ("src/main.rs", "mod a;\nmod b;\nfn main() {}\n"),
        ("src/a.rs", "use crate::b::B;\npub struct A;\n"),
        (
            "src/b.rs",
            "pub struct B;\n\nfn f() -> crate::a::A { crate::a::A }\n",
        ),
    ]);
    assert_eq!(
        cycles,
        ["dgkf: a -> b -> a\n    a -> b: src/a.rs:1\n    b -> a: src/b.rs:3"]
    );
}

#[test]
fn a_tree_without_a_cycle_passes() {
    let cycles = cycles_of(&[
        (
            "src/main.rs",
            "mod a;\nmod b;\npub use a::A;\npub struct Error;\nfn main() { a::f() }\n",
        ),
        // The root → a, b → a, a → the root (no edge), a's re-export from b is no edge.
        (
            "src/a.rs",
            "pub use crate::b::B;\npub struct A(crate::Error);\npub fn f() {}\n",
        ),
        (
            "src/b.rs",
            "use crate::a::A;\npub struct B;\nfn f(_: A) {}\n",
        ),
        ("crates/x/src/lib.rs", "pub mod p;\npub mod q;\n"),
        ("crates/x/src/p.rs", "pub fn p() { super::q::q() }\n"),
        ("crates/x/src/q.rs", "pub fn q() {}\n"),
    ]);
    assert!(cycles.is_empty(), "{cycles:?}");
}

#[test]
fn a_cycle_through_a_re_export_is_found() {
    // a uses B through the root's re-export, but B is defined in b::inner, which uses a.
    let cycles = cycles_of(&[
        (
            "crates/x/src/lib.rs",
            "mod a;\nmod b;\npub use b::{Other, inner::B as Bee};\n",
        ),
        ("crates/x/src/a.rs", "use crate::Bee;\npub fn a() {}\n"),
        ("crates/x/src/b.rs", "pub mod inner;\npub struct Other;\n"),
        (
            "crates/x/src/b/inner.rs",
            "pub struct B;\nfn f() { crate::a::a() }\n",
        ),
    ]);
    assert_eq!(
        cycles,
        [
            "crates/x: a -> b::inner -> a\n    a -> b::inner: crates/x/src/a.rs:1\n    \
          b::inner -> a: crates/x/src/b/inner.rs:2"
        ]
    );
    // A glob re-export is followed too.
    let cycles = cycles_of(&[
        ("crates/x/src/lib.rs", "mod a;\nmod b;\npub use b::*;\n"),
        ("crates/x/src/a.rs", "pub fn a() { crate::helper() }\n"),
        ("crates/x/src/b.rs", "pub fn helper() { crate::a::a() }\n"),
    ]);
    assert_eq!(cycles.len(), 1, "{cycles:?}");
    assert!(cycles[0].starts_with("crates/x: a -> b -> a"), "{cycles:?}");
}

#[test]
fn a_cycle_through_super_is_found() {
    let cycles = cycles_of(&[
        ("crates/x/src/lib.rs", "pub mod outer;\n"),
        (
            "crates/x/src/outer.rs",
            "mod inner;\nmod other;\npub fn o() { self::other::f() }\n",
        ),
        (
            "crates/x/src/outer/inner.rs",
            "pub fn i() { super::super::outer::o() }\n",
        ),
        (
            "crates/x/src/outer/other.rs",
            "use super::{inner::{self, i as eye}};\npub fn f() { eye() }\n",
        ),
    ]);
    // outer → other → inner → outer.
    assert_eq!(cycles.len(), 1, "{cycles:?}");
    assert!(
        cycles[0].starts_with("crates/x: outer -> outer::other -> outer::inner -> outer"),
        "{cycles:?}"
    );
    // A cycle between a file's inline module and its parent, by `super::`.
    let cycles = cycles_of(&[
        ("crates/x/src/lib.rs", "mod m;\n"),
        (
            "crates/x/src/m.rs",
            "mod idx {\n  pub const A: usize = super::B;\n}\nconst B: usize = idx::A;\n",
        ),
    ]);
    assert_eq!(
        cycles,
        [
            "crates/x: m -> m::idx -> m\n    m -> m::idx: crates/x/src/m.rs:4\n    \
          m::idx -> m: crates/x/src/m.rs:2"
        ]
    );
}

#[test]
fn comments_strings_and_tests_make_no_edges() {
    let cycles = cycles_of(&[
        ("crates/x/src/lib.rs", "mod a;\nmod b;\n"),
        ("crates/x/src/a.rs", "pub fn a() { crate::b::b() }\n"),
        (
            "crates/x/src/b.rs",
            r####"//! Not `crate::a::a` in a doc comment.
/* crate::a::a() /* nested crate::a::a */ still a comment crate::a::a */
/// crate::a::a
pub fn b() -> &'static str {
    let _c = 'a';
    let _q = '\'';
    let _s = "crate::a::a() \" crate::a::a";
    let _r = r#"crate::a::a() "# ;
    let _rr = r##"crate::a "# crate::a::a "##;
    let _b = b"crate::a::a";
    "done"
}
fn g<'a>(x: &'a str) -> &'a str { x }
#[cfg(test)]
fn helper() { crate::a::a() }
#[cfg(test)]
use crate::a::a;
mod tests {
    fn t() { crate::a::a() }
}
#[test]
fn t() { crate::a::a() }
"####,
        ),
    ]);
    assert!(cycles.is_empty(), "{cycles:?}");
    // The same file with a real reference at its end does have the cycle (the lexer found
    // its way back out of every literal).
    let cycles = cycles_of(&[
        ("crates/x/src/lib.rs", "mod a;\nmod b;\n"),
        ("crates/x/src/a.rs", "pub fn a() { crate::b::b() }\n"),
        (
            "crates/x/src/b.rs",
            "/* /* */ */ pub fn b() { let _ = ('\\'', \"\\\"\", r#\"\"#, 'x', b'y'); }\n\
             fn g<'a>() { crate::a::a() }\n",
        ),
    ]);
    assert_eq!(cycles.len(), 1, "{cycles:?}");
    assert!(
        cycles[0].contains("b -> a: crates/x/src/b.rs:2"),
        "{cycles:?}"
    );
}

#[test]
fn test_modules_and_files_are_left_out() {
    let cycles = cycles_of(&[
        ("crates/x/src/lib.rs", "mod a;\nmod b;\n"),
        (
            "crates/x/src/a.rs",
            "pub fn a() { crate::b::b() }\n#[cfg(test)]\nmod a_tests;\n",
        ),
        ("crates/x/src/a/a_tests.rs", "use crate::b::b;\n"),
        (
            "crates/x/src/b.rs",
            "pub fn b() {}\n#[cfg(test)]\nmod more {\n    use crate::a::a;\n}\n",
        ),
    ]);
    assert!(cycles.is_empty(), "{cycles:?}");
    let dir = tree(&[
        ("crates/x/src/lib.rs", "mod a;\n"),
        ("crates/x/src/a.rs", "#[cfg(test)]\nmod a_tests;\n"),
        ("crates/x/src/a/a_tests.rs", "\n"),
    ]);
    let tests = test_files(dir.path()).unwrap();
    assert_eq!(
        tests.into_iter().collect::<Vec<_>>(),
        [dir.path().join("crates/x/src/a/a_tests.rs")]
    );
}

#[test]
fn module_paths_follow_files_mod_rs_and_path_attributes() {
    // c (at other/c_file.rs by its #[path]) calls `c_calls`; a (a/mod.rs) calls c.
    let with_c_calling = |c_calls: &str| {
        let c_file = format!("pub fn c() {{ {c_calls}() }}\n");
        cycles_of(&[
            (
                "crates/x/src/lib.rs",
                "pub mod a;\n#[path = \"other/c_file.rs\"]\nmod c;\n",
            ),
            (
                "crates/x/src/a/mod.rs",
                "pub mod b;\npub fn a() { crate::c::c() }\n",
            ),
            ("crates/x/src/a/b.rs", "pub fn b() {}\n"),
            ("crates/x/src/other/c_file.rs", &c_file),
        ])
    };
    let cycles = with_c_calling("crate::a::b::b");
    assert!(cycles.is_empty(), "{cycles:?}");
    let cycles = with_c_calling("crate::a::a");
    assert_eq!(
        cycles,
        [
            "crates/x: a -> c -> a\n    a -> c: crates/x/src/a/mod.rs:2\n    \
          c -> a: crates/x/src/other/c_file.rs:1"
        ]
    );
}

#[test]
fn use_trees_are_read_leaf_by_leaf() {
    let mut tokens_leaves = Vec::new();
    let t = tokenize("use crate::{a::B, c::{self, D as E, f::*}, g};");
    let end = parse_use_tree(&t, 1, &[], &mut tokens_leaves);
    assert!(t[end].is_punct(';'));
    let leaves: Vec<(String, Option<String>, bool)> = tokens_leaves
        .into_iter()
        .map(|(i, _)| (i.path.join("::"), i.name, i.glob))
        .collect();
    let s = |x: &str| x.to_string();
    assert_eq!(
        leaves,
        [
            (s("crate::a::B"), Some(s("B")), false),
            (s("crate::c"), Some(s("c")), false),
            (s("crate::c::D"), Some(s("E")), false),
            (s("crate::c::f"), None, true),
            (s("crate::g"), Some(s("g")), false),
        ]
    );
    // A module reached by a child module's name in a `use`, and in the code.
    let cycles = cycles_of(&[
        ("crates/x/src/lib.rs", "mod a;\n"),
        ("crates/x/src/a.rs", "mod b;\nuse b::{B};\npub struct A;\n"),
        (
            "crates/x/src/a/b.rs",
            "pub struct B;\nfn f() -> super::A { super::A }\n",
        ),
    ]);
    assert_eq!(cycles.len(), 1, "{cycles:?}");
    let cycles = cycles_of(&[
        ("crates/x/src/lib.rs", "mod a;\n"),
        (
            "crates/x/src/a.rs",
            "mod b;\npub struct A;\nfn g() { b::f(); }\n",
        ),
        (
            "crates/x/src/a/b.rs",
            "pub fn f() -> super::A { super::A }\n",
        ),
    ]);
    assert_eq!(cycles.len(), 1, "{cycles:?}");
}

#[test]
fn lines_are_counted_before_the_tests() {
    let src = "// a comment\n\nfn a() {}\n/* two\nlines */\nconst S: &str = \"x\ny\";\n\
               #[cfg(test)]\nmod x_tests;\n#[cfg(test)]\nmod tests {\n    fn t() {}\n}\n";
    // 9 lines before `#[cfg(test)] mod tests {`; 5 of code: the fn's, the string's two and
    // the two of the `#[cfg(test)] mod x_tests;` declaration.
    assert_eq!(lines_before_tests(src), (9, 5));
    assert_eq!(lines_before_tests("fn a() {}\n\nfn b() {}\n"), (3, 2));
}

#[test]
fn oversize_files_are_found_unless_excused() {
    let big = "fn f() {}\n".repeat(901);
    let ok = format!(
        "{}#[cfg(test)]\nmod tests {{\n{big}}}\n",
        "fn f() {}\n".repeat(900)
    );
    let files = [
        ("src/main.rs", "mod cmd;\nfn main() {}\n"),
        ("src/cmd/mod.rs", "\n"),
        ("crates/x/src/lib.rs", big.as_str()),
        ("crates/y/src/lib.rs", ok.as_str()),
        ("crates/z/src/lib.rs", big.as_str()),
        (
            "docs/architecture.md",
            "# A\n- `crates/z/src/lib.rs` — not this section\n\n## Files above 900 lines\n\n\
             - `crates/z/src/lib.rs` — one table, generated\n- `crates/x/src/lib.rs`\n\n## B\n",
        ),
    ];
    let dir = tree(&files);
    assert_eq!(
        oversize_files(dir.path()).unwrap(),
        ["crates/x/src/lib.rs: 901 lines before its tests"]
    );
    let mut files = files;
    files[5].1 = "# Architecture\n";
    let dir = tree(&files);
    assert_eq!(
        oversize_files(dir.path()).unwrap(),
        [
            "crates/x/src/lib.rs: 901 lines before its tests",
            "crates/z/src/lib.rs: 901 lines before its tests"
        ]
    );
}

#[test]
fn the_root_package_size_check_counts_code_lines() {
    let code = |n: usize| "fn f() {}\n// c\n\n".repeat(n);
    let (a, b, c) = (code(400), code(501), code(499));
    let dir = tree(&[("src/main.rs", a.as_str()), ("src/cmd.rs", a.as_str())]);
    assert_eq!(root_package_size(dir.path()).unwrap(), (800, vec![]));
    let dir = tree(&[("src/main.rs", b.as_str()), ("src/cmd.rs", c.as_str())]);
    assert_eq!(
        root_package_size(dir.path()).unwrap(),
        (
            1000,
            vec![
                "src/: 1000 code lines (under 1 000)".to_string(),
                "src/main.rs: 501 code lines (at most 500)".to_string()
            ]
        )
    );
}

#[test]
fn threads_and_estimation_in_src_cmd_are_found() {
    let dir = tree(&[
        ("src/main.rs", "fn main() { std::thread::spawn(|| {}); }\n"),
        (
            "src/cmd/run.rs",
            "// std::thread in a comment\nuse std::thread;\nfn f() {\n    thread::scope(|s| {\n        s.spawn(|| {});\n    });\n    dgkf_nav::x();\n}\nconst S: &str = \"spawn(\";\n#[cfg(test)]\nmod tests {\n    fn t() { std::thread::spawn(|| {}); }\n}\n",
        ),
        ("src/cmd/ok.rs", "fn f() { dgkf_engine::process(); }\n"),
    ]);
    assert_eq!(
        threads_or_estimation_in_cmd(dir.path()).unwrap(),
        [
            "src/cmd/run.rs:2: std::thread",
            "src/cmd/run.rs:4: thread::scope",
            "src/cmd/run.rs:5: spawn(",
            "src/cmd/run.rs:7: estimation"
        ]
    );
}
