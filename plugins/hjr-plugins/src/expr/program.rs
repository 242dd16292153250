//! Expression trees compiled into one straight-line program shared by all of a model's
//! terms, evaluated either at one state or along a whole grid row.
//!
//! Each operation is classified by what it depends on, which is what makes the row path
//! fast: a *constant* is folded at compile time; a *row scalar* (leading states, time) is
//! computed once per row; a *last-axis* value (the last state alone, like `cos ψ` of Air3D)
//! is tabled once per solve along the grid's last axis; only *mixed* operations run
//! elementwise over the row. Common subexpressions are computed once. The point and row
//! paths apply the same `f64` operations in the same order, so their values are equal bit
//! for bit.

use super::parse::{Binary, Tree, Unary};
use std::collections::HashMap;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Class {
    Constant,
    /// Depends on leading states or the time: one value per row.
    Scalar,
    /// Depends on the last state alone: a table along the last axis.
    Last,
    /// Depends on the last state and something else: computed along the row.
    Mixed,
}

impl Class {
    fn join(self, other: Class) -> Class {
        use Class::*;
        match (self, other) {
            (Constant, c) | (c, Constant) => c,
            (Scalar, Scalar) => Scalar,
            (Last, Last) => Last,
            _ => Mixed,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Kind {
    /// The bits of the value (hashable).
    Constant(u64),
    Input(usize),
    Unary(Unary, usize),
    Binary(Binary, usize, usize),
}

#[derive(Debug, Clone)]
struct Op {
    kind: Kind,
    class: Class,
    /// Where a last-axis op's values live in the table, if any op outside the table reads it.
    column: Option<usize>,
    /// Where a mixed op's values live in the row scratch.
    slot: Option<usize>,
}

/// The compiled program: its ops in evaluation order, and which op each output is.
#[derive(Debug, Clone)]
pub struct Program {
    ops: Vec<Op>,
    outputs: Vec<usize>,
    /// Input slot of the last state coordinate; the time is slot `last + 1`.
    last: usize,
    columns: usize,
    slots: usize,
    reads_time: bool,
}

/// A value along a row: the same number at every node, or one per node.
enum Along<'a> {
    Same(f64),
    Each(&'a [f64]),
}

impl Program {
    /// Compiles `trees` (the outputs, in order) over `states` state coordinates.
    pub fn compile(trees: &[Tree], states: usize) -> Program {
        let mut b = Builder { ops: Vec::new(), seen: HashMap::new(), last: states - 1 };
        let outputs = trees.iter().map(|t| b.add(t)).collect();
        let mut p = Program { ops: b.ops, outputs, last: states - 1, columns: 0, slots: 0, reads_time: false };
        p.reads_time = p.ops.iter().any(|o| o.kind == Kind::Input(states));
        // A last-axis op gets a column when something not in the table reads it (a mixed op
        // or an output): what the row path needs, and nothing more.
        let mut needed = vec![false; p.ops.len()];
        for o in &p.outputs {
            needed[*o] = true;
        }
        for op in p.ops.iter().filter(|o| o.class == Class::Mixed) {
            for a in operands(op.kind) {
                needed[a] = true;
            }
        }
        for (i, op) in p.ops.iter_mut().enumerate() {
            if op.class == Class::Last && needed[i] {
                op.column = Some(p.columns);
                p.columns += 1;
            }
            if op.class == Class::Mixed {
                op.slot = Some(p.slots);
                p.slots += 1;
            }
        }
        p
    }

    /// Whether any output reads the time.
    pub fn reads_time(&self) -> bool {
        self.reads_time
    }

    /// The constant value of output `o`, if it is one.
    pub fn constant_output(&self, o: usize) -> Option<f64> {
        match self.ops[self.outputs[o]].kind {
            Kind::Constant(bits) => Some(f64::from_bits(bits)),
            _ => None,
        }
    }

    /// Every output at the state `x` and time `t`, into `out`; `scratch` holds one value per op.
    pub fn eval_point(&self, x: &[f64], t: f64, scratch: &mut Vec<f64>, out: &mut [f64]) {
        scratch.resize(self.ops.len(), 0.0);
        for (i, op) in self.ops.iter().enumerate() {
            scratch[i] = match op.kind {
                Kind::Constant(bits) => f64::from_bits(bits),
                Kind::Input(s) if s == self.last + 1 => t,
                Kind::Input(s) => x[s],
                Kind::Unary(f, a) => f.apply(scratch[a]),
                Kind::Binary(f, a, b) => f.apply(scratch[a], scratch[b]),
            };
        }
        for (o, &i) in out.iter_mut().zip(&self.outputs) {
            *o = scratch[i];
        }
    }

    /// The last-axis table: one column per last-axis op the row path reads, along `last`.
    pub fn table(&self, last: &[f64]) -> Vec<Vec<f64>> {
        let mut values = vec![Vec::new(); self.ops.len()];
        let mut columns = vec![Vec::new(); self.columns];
        for (i, op) in self.ops.iter().enumerate().filter(|(_, o)| o.class == Class::Last) {
            values[i] = match op.kind {
                Kind::Input(_) => last.to_vec(),
                Kind::Unary(f, a) => values[a].iter().map(|&v| f.apply(v)).collect(),
                Kind::Binary(f, a, b) => {
                    let (va, vb) = (self.along_table(&values, a), self.along_table(&values, b));
                    (0..last.len()).map(|j| f.apply(va(j), vb(j))).collect()
                }
                Kind::Constant(_) => unreachable!("constants are not last-axis ops"),
            };
            if let Some(c) = op.column {
                columns[c] = values[i].clone();
            }
        }
        columns
    }

    /// A table operand: a constant or an earlier last-axis op's values.
    fn along_table<'a>(&self, values: &'a [Vec<f64>], a: usize) -> impl Fn(usize) -> f64 + 'a {
        let constant = match self.ops[a].kind {
            Kind::Constant(bits) => Some(f64::from_bits(bits)),
            _ => None,
        };
        let v = &values[a];
        move |j| constant.unwrap_or_else(|| v[j])
    }

    /// Every output along a row. `x` holds the leading states (the last entry is ignored),
    /// `table` the row's part of [`Program::table`] (column `c` at the row's nodes),
    /// `scalars` one value per op and `rows` one row per mixed op (scratch); `write(o, v)`
    /// receives output `o` as one value for the whole row or one per node.
    #[allow(clippy::too_many_arguments)]
    pub fn eval_row<'t>(
        &self,
        x: &[f64],
        t: f64,
        len: usize,
        table: &dyn Fn(usize) -> &'t [f64],
        scalars: &mut Vec<f64>,
        rows: &mut Vec<f64>,
        mut write: impl FnMut(usize, RowValue),
    ) {
        scalars.resize(self.ops.len(), 0.0);
        rows.resize(self.slots * len, 0.0);
        for (i, op) in self.ops.iter().enumerate() {
            match op.class {
                Class::Constant | Class::Scalar => {
                    scalars[i] = match op.kind {
                        Kind::Constant(bits) => f64::from_bits(bits),
                        Kind::Input(s) if s == self.last + 1 => t,
                        Kind::Input(s) => x[s],
                        Kind::Unary(f, a) => f.apply(scalars[a]),
                        Kind::Binary(f, a, b) => f.apply(scalars[a], scalars[b]),
                    }
                }
                Class::Last => {}
                Class::Mixed => {
                    let slot = op.slot.expect("mixed ops have a slot");
                    // Operands come earlier in the program, so their slots are below ours.
                    let (done, rest) = rows.split_at_mut(slot * len);
                    let out = &mut rest[..len];
                    let along = |a: usize| self.along(a, scalars, table, done, len);
                    match op.kind {
                        Kind::Unary(f, a) => match along(a) {
                            Along::Each(v) => out.iter_mut().zip(v).for_each(|(o, &v)| *o = f.apply(v)),
                            Along::Same(_) => unreachable!("a mixed op reads a mixed or last-axis value"),
                        },
                        Kind::Binary(f, a, b) => binary_row(f, along(a), along(b), out),
                        _ => unreachable!("inputs and constants are never mixed"),
                    }
                }
            }
        }
        for (o, &i) in self.outputs.iter().enumerate() {
            let value = match self.along(i, scalars, table, rows, len) {
                Along::Same(v) => RowValue::Same(v),
                Along::Each(v) => RowValue::Each(v),
            };
            write(o, value);
        }
    }

    fn along<'a, 'b: 'a>(
        &self,
        i: usize,
        scalars: &[f64],
        table: &dyn Fn(usize) -> &'b [f64],
        rows: &'a [f64],
        len: usize,
    ) -> Along<'a> {
        let op = &self.ops[i];
        match op.class {
            Class::Constant | Class::Scalar => Along::Same(scalars[i]),
            Class::Last => Along::Each(table(op.column.expect("read last-axis ops have a column"))),
            Class::Mixed => {
                let slot = op.slot.expect("mixed ops have a slot");
                Along::Each(&rows[slot * len..(slot + 1) * len])
            }
        }
    }
}

/// An output along a row.
pub enum RowValue<'a> {
    Same(f64),
    Each(&'a [f64]),
}

/// `f(a, b)` elementwise, one loop per operand pairing so each vectorizes.
#[inline(always)]
fn binary_row(f: Binary, a: Along, b: Along, out: &mut [f64]) {
    macro_rules! each {
        ($op:expr) => {{
            let op = $op;
            match (a, b) {
                (Along::Each(a), Along::Each(b)) => {
                    out.iter_mut().zip(a.iter().zip(b)).for_each(|(o, (&a, &b))| *o = op(a, b))
                }
                (Along::Each(a), Along::Same(b)) => out.iter_mut().zip(a).for_each(|(o, &a)| *o = op(a, b)),
                (Along::Same(a), Along::Each(b)) => out.iter_mut().zip(b).for_each(|(o, &b)| *o = op(a, b)),
                (Along::Same(a), Along::Same(b)) => out.fill(op(a, b)),
            }
        }};
    }
    match f {
        Binary::Add => each!(|a: f64, b: f64| a + b),
        Binary::Sub => each!(|a: f64, b: f64| a - b),
        Binary::Mul => each!(|a: f64, b: f64| a * b),
        Binary::Div => each!(|a: f64, b: f64| a / b),
        f => each!(|a: f64, b: f64| f.apply(a, b)),
    }
}

fn operands(kind: Kind) -> impl Iterator<Item = usize> {
    let (a, b) = match kind {
        Kind::Constant(_) | Kind::Input(_) => (None, None),
        Kind::Unary(_, a) => (Some(a), None),
        Kind::Binary(_, a, b) => (Some(a), Some(b)),
    };
    a.into_iter().chain(b)
}

struct Builder {
    ops: Vec<Op>,
    seen: HashMap<Kind, usize>,
    last: usize,
}

impl Builder {
    fn push(&mut self, kind: Kind, class: Class) -> usize {
        *self.seen.entry(kind).or_insert_with(|| {
            self.ops.push(Op { kind, class, column: None, slot: None });
            self.ops.len() - 1
        })
    }
    fn constant(&mut self, v: f64) -> usize {
        self.push(Kind::Constant(v.to_bits()), Class::Constant)
    }
    fn value(&self, i: usize) -> Option<f64> {
        match self.ops[i].kind {
            Kind::Constant(bits) => Some(f64::from_bits(bits)),
            _ => None,
        }
    }
    fn add(&mut self, tree: &Tree) -> usize {
        match tree {
            Tree::Number(v) => self.constant(*v),
            Tree::Input(s) => {
                let class = if *s == self.last { Class::Last } else { Class::Scalar };
                self.push(Kind::Input(*s), class)
            }
            Tree::Unary(f, a) => {
                let a = self.add(a);
                match self.value(a) {
                    Some(v) => self.constant(f.apply(v)),
                    None => self.push(Kind::Unary(*f, a), self.ops[a].class),
                }
            }
            Tree::Binary(f, a, b) => {
                let (a, b) = (self.add(a), self.add(b));
                match (self.value(a), self.value(b)) {
                    (Some(x), Some(y)) => self.constant(f.apply(x, y)),
                    // A small integer power is repeated multiplication (`powi`): faster than
                    // `powf` and exact for squares, as a model written in Rust would be.
                    (None, Some(k)) if *f == Binary::Pow && k.fract() == 0.0 && k.abs() <= 16.0 => {
                        self.push(Kind::Unary(Unary::PowI(k as i32), a), self.ops[a].class)
                    }
                    _ => {
                        let class = self.ops[a].class.join(self.ops[b].class);
                        self.push(Kind::Binary(*f, a, b), class)
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::parse::{parse, Meaning, Names};
    use super::*;

    /// States a, b, c (c is the last), time t.
    struct Abc;
    impl Names for Abc {
        fn meaning(&self, name: &str) -> Option<Meaning> {
            ["a", "b", "c", "t"].iter().position(|n| *n == name).map(Meaning::Input)
        }
        fn known(&self) -> String {
            "a, b, c, t".into()
        }
    }

    #[test]
    fn the_row_path_equals_the_point_path_bit_for_bit_for_every_dependence() {
        let texts = [
            "2 * 3 + 1",                      // constant
            "a * b - t",                      // row scalar
            "cos(c) * 5 - 1",                 // last axis
            "a * sin(c) + b^2 / (1 + c^2)",   // mixed
            "max(c, a) + atan2(c, b) * t",    // mixed binary functions
            "exp(-c^2) * sqrt(abs(a)) + c^3", // shares c^2 with nothing; powi
            "c",                              // the input itself
        ];
        let trees: Vec<Tree> = texts.iter().map(|t| parse(t, &Abc).unwrap()).collect();
        let p = Program::compile(&trees, 3);
        assert!(p.reads_time());
        assert_eq!(p.constant_output(0), Some(7.0));
        let last: Vec<f64> = (0..37).map(|j| -2.0 + 0.11 * j as f64).collect();
        let table = p.table(&last);
        let (start, len) = (5, 20);
        let column = |c: usize| &table[c][start..start + len];
        let (x, t) = ([0.7, -1.3, f64::NAN], 0.25);
        let (mut scalars, mut rows) = (Vec::new(), Vec::new());
        let mut got = vec![vec![0.0; len]; texts.len()];
        p.eval_row(&x, t, len, &column, &mut scalars, &mut rows, |o, v| match v {
            RowValue::Same(v) => got[o].fill(v),
            RowValue::Each(v) => got[o].copy_from_slice(v),
        });
        let mut point = vec![0.0; texts.len()];
        let mut scratch = Vec::new();
        for i in 0..len {
            p.eval_point(&[x[0], x[1], last[start + i]], t, &mut scratch, &mut point);
            for o in 0..texts.len() {
                assert_eq!(got[o][i].to_bits(), point[o].to_bits(), "{} at node {i}", texts[o]);
            }
        }
        // And the point path is the formula.
        let (a, b, c) = (x[0], x[1], last[start]);
        p.eval_point(&[a, b, c], t, &mut scratch, &mut point);
        let want = a * c.sin() + b * b / (1.0 + c * c);
        assert!((point[3] - want).abs() < 1e-14);
    }

    #[test]
    fn common_subexpressions_are_computed_once() {
        let trees: Vec<Tree> =
            ["sin(c) * a", "sin(c) + 1", "a * sin(c)"].iter().map(|t| parse(t, &Abc).unwrap()).collect();
        let p = Program::compile(&trees, 3);
        let sines = p.ops.iter().filter(|o| matches!(o.kind, Kind::Unary(Unary::Sin, _))).count();
        assert_eq!(sines, 1);
        // `sin(c) + 1` is tabled whole: no row work for it.
        assert_eq!(p.ops[p.outputs[1]].class, Class::Last);
    }
}
