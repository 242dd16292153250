//! The expression language of `Expr` models: numbers, names, `+ − * / ^` (or `**`),
//! parentheses and calls of a fixed set of functions, parsed by recursive descent into a
//! tree. Errors carry the character position (1-based) and what was expected there.

/// A parsed expression. Names are resolved while parsing (see [`Names`]), so a tree holds
/// only numbers and input slots.
#[derive(Debug, Clone, PartialEq)]
pub enum Tree {
    Number(f64),
    /// Input slot: a state coordinate (`0..n`) or the time (`n`).
    Input(usize),
    Unary(Unary, Box<Tree>),
    Binary(Binary, Box<Tree>, Box<Tree>),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Unary {
    Neg,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Exp,
    Ln,
    Sqrt,
    Abs,
    /// `x^k` for a small integer constant `k` (repeated multiplication, exact for squares).
    PowI(i32),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Binary {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
    Atan2,
    Min,
    Max,
}

impl Unary {
    #[inline(always)]
    pub fn apply(self, a: f64) -> f64 {
        match self {
            Unary::Neg => -a,
            Unary::Sin => a.sin(),
            Unary::Cos => a.cos(),
            Unary::Tan => a.tan(),
            Unary::Asin => a.asin(),
            Unary::Acos => a.acos(),
            Unary::Atan => a.atan(),
            Unary::Sinh => a.sinh(),
            Unary::Cosh => a.cosh(),
            Unary::Tanh => a.tanh(),
            Unary::Exp => a.exp(),
            Unary::Ln => a.ln(),
            Unary::Sqrt => a.sqrt(),
            Unary::Abs => a.abs(),
            Unary::PowI(k) => a.powi(k),
        }
    }
}

impl Binary {
    #[inline(always)]
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            Binary::Add => a + b,
            Binary::Sub => a - b,
            Binary::Mul => a * b,
            Binary::Div => a / b,
            Binary::Pow => a.powf(b),
            Binary::Atan2 => a.atan2(b),
            Binary::Min => a.min(b),
            Binary::Max => a.max(b),
        }
    }
}

const UNARY: [(&str, Unary); 15] = [
    ("sin", Unary::Sin),
    ("cos", Unary::Cos),
    ("tan", Unary::Tan),
    ("asin", Unary::Asin),
    ("acos", Unary::Acos),
    ("atan", Unary::Atan),
    ("sinh", Unary::Sinh),
    ("cosh", Unary::Cosh),
    ("tanh", Unary::Tanh),
    ("exp", Unary::Exp),
    ("ln", Unary::Ln),
    ("log", Unary::Ln),
    ("sqrt", Unary::Sqrt),
    ("abs", Unary::Abs),
    ("neg", Unary::Neg),
];

const BINARY: [(&str, Binary); 4] =
    [("atan2", Binary::Atan2), ("min", Binary::Min), ("max", Binary::Max), ("pow", Binary::Pow)];

/// The functions an expression may call, for messages.
pub fn function_names() -> String {
    let names: Vec<&str> = UNARY.iter().map(|(n, _)| *n).chain(BINARY.iter().map(|(n, _)| *n)).collect();
    names.join(", ")
}

/// What a name in an expression means.
pub enum Meaning {
    Input(usize),
    Number(f64),
}

/// Resolves names: states, the time, parameters and constants.
pub trait Names {
    fn meaning(&self, name: &str) -> Option<Meaning>;
    /// The names an expression may use, for messages.
    fn known(&self) -> String;
}

/// Where and why an expression failed to parse.
#[derive(Debug, Clone, PartialEq)]
pub struct ParseError {
    /// 1-based character position.
    pub at: usize,
    pub message: String,
}

pub fn parse(text: &str, names: &dyn Names) -> Result<Tree, ParseError> {
    let chars: Vec<char> = text.chars().collect();
    let mut p = Parser { chars, at: 0, names };
    let tree = p.sum()?;
    p.skip_space();
    match p.peek() {
        None => Ok(tree),
        Some(c) => Err(p.error(format!("expected an operator or the end, found `{c}`"))),
    }
}

struct Parser<'a> {
    chars: Vec<char>,
    at: usize,
    names: &'a dyn Names,
}

impl Parser<'_> {
    fn peek(&self) -> Option<char> {
        self.chars.get(self.at).copied()
    }
    fn skip_space(&mut self) {
        while self.peek().is_some_and(char::is_whitespace) {
            self.at += 1;
        }
    }
    fn error(&self, message: String) -> ParseError {
        ParseError { at: self.at + 1, message }
    }
    fn found(&self) -> String {
        match self.peek() {
            Some(c) => format!("`{c}`"),
            None => "the end".into(),
        }
    }
    /// Consumes `c` after optional space.
    fn eat(&mut self, c: char) -> bool {
        self.skip_space();
        if self.peek() == Some(c) {
            self.at += 1;
            true
        } else {
            false
        }
    }
    fn sum(&mut self) -> Result<Tree, ParseError> {
        let mut left = self.product()?;
        loop {
            let op = if self.eat('+') {
                Binary::Add
            } else if self.eat('-') {
                Binary::Sub
            } else {
                return Ok(left);
            };
            left = Tree::Binary(op, Box::new(left), Box::new(self.product()?));
        }
    }
    fn product(&mut self) -> Result<Tree, ParseError> {
        let mut left = self.signed()?;
        loop {
            self.skip_space();
            // `**` is a power (Python's spelling), handled below.
            let op = if self.peek() == Some('*') && self.chars.get(self.at + 1) != Some(&'*') {
                self.at += 1;
                Binary::Mul
            } else if self.eat('/') {
                Binary::Div
            } else {
                return Ok(left);
            };
            left = Tree::Binary(op, Box::new(left), Box::new(self.signed()?));
        }
    }
    /// Unary signs bind looser than powers: `-x^2 = -(x^2)`.
    fn signed(&mut self) -> Result<Tree, ParseError> {
        if self.eat('-') {
            return Ok(Tree::Unary(Unary::Neg, Box::new(self.signed()?)));
        }
        if self.eat('+') {
            return self.signed();
        }
        self.power()
    }
    fn power(&mut self) -> Result<Tree, ParseError> {
        let base = self.atom()?;
        self.skip_space();
        let is_power = if self.peek() == Some('^') {
            self.at += 1;
            true
        } else if self.peek() == Some('*') && self.chars.get(self.at + 1) == Some(&'*') {
            self.at += 2;
            true
        } else {
            false
        };
        if !is_power {
            return Ok(base);
        }
        // Right associative, and the exponent may carry a sign: `x^-2`, `2^3^2 = 2^9`.
        let exponent = self.signed()?;
        Ok(Tree::Binary(Binary::Pow, Box::new(base), Box::new(exponent)))
    }
    fn atom(&mut self) -> Result<Tree, ParseError> {
        self.skip_space();
        match self.peek() {
            Some('(') => {
                self.at += 1;
                let inner = self.sum()?;
                if !self.eat(')') {
                    return Err(self.error(format!("expected `)`, found {}", self.found())));
                }
                Ok(inner)
            }
            Some(c) if c.is_ascii_digit() || c == '.' => self.number(),
            Some(c) if c.is_alphabetic() || c == '_' => self.name(),
            _ => Err(self.error(format!("expected a number, a name or `(`, found {}", self.found()))),
        }
    }
    fn number(&mut self) -> Result<Tree, ParseError> {
        let start = self.at;
        let digits = |p: &mut Self| {
            while p.peek().is_some_and(|c| c.is_ascii_digit()) {
                p.at += 1;
            }
        };
        digits(self);
        if self.peek() == Some('.') {
            self.at += 1;
            digits(self);
        }
        if matches!(self.peek(), Some('e' | 'E')) {
            let mark = self.at;
            self.at += 1;
            if matches!(self.peek(), Some('+' | '-')) {
                self.at += 1;
            }
            if self.peek().is_some_and(|c| c.is_ascii_digit()) {
                digits(self);
            } else {
                // `2e` is not a number; `2*e` would have been written with the operator.
                self.at = mark;
            }
        }
        let text: String = self.chars[start..self.at].iter().collect();
        text.parse::<f64>()
            .map(Tree::Number)
            .map_err(|_| ParseError { at: start + 1, message: format!("expected a number, found `{text}`") })
    }
    fn name(&mut self) -> Result<Tree, ParseError> {
        let start = self.at;
        while self.peek().is_some_and(|c| c.is_alphanumeric() || c == '_') {
            self.at += 1;
        }
        let name: String = self.chars[start..self.at].iter().collect();
        self.skip_space();
        if self.peek() == Some('(') {
            self.at += 1;
            return self.call(&name, start);
        }
        match self.names.meaning(&name) {
            Some(Meaning::Input(slot)) => Ok(Tree::Input(slot)),
            Some(Meaning::Number(v)) => Ok(Tree::Number(v)),
            None => Err(ParseError {
                at: start + 1,
                message: format!("unknown name `{name}` (expected one of: {})", self.names.known()),
            }),
        }
    }
    fn call(&mut self, name: &str, start: usize) -> Result<Tree, ParseError> {
        let mut args = vec![self.sum()?];
        while self.eat(',') {
            args.push(self.sum()?);
        }
        if !self.eat(')') {
            return Err(self.error(format!("expected `,` or `)`, found {}", self.found())));
        }
        let arity_error = |want: usize, got: usize| ParseError {
            at: start + 1,
            message: format!("`{name}` takes {want} argument{}, got {got}", if want == 1 { "" } else { "s" }),
        };
        if let Some((_, f)) = UNARY.iter().find(|(n, _)| *n == name) {
            let [a] = <[Tree; 1]>::try_from(args).map_err(|a| arity_error(1, a.len()))?;
            return Ok(Tree::Unary(*f, Box::new(a)));
        }
        if let Some((_, f)) = BINARY.iter().find(|(n, _)| *n == name) {
            let [a, b] = <[Tree; 2]>::try_from(args).map_err(|a| arity_error(2, a.len()))?;
            return Ok(Tree::Binary(*f, Box::new(a), Box::new(b)));
        }
        Err(ParseError {
            at: start + 1,
            message: format!("unknown function `{name}` (expected one of: {})", function_names()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Xy;
    impl Names for Xy {
        fn meaning(&self, name: &str) -> Option<Meaning> {
            match name {
                "x" => Some(Meaning::Input(0)),
                "y" => Some(Meaning::Input(1)),
                "k" => Some(Meaning::Number(3.0)),
                _ => None,
            }
        }
        fn known(&self) -> String {
            "x, y, k".into()
        }
    }

    fn eval(t: &Tree, x: f64, y: f64) -> f64 {
        match t {
            Tree::Number(v) => *v,
            Tree::Input(0) => x,
            Tree::Input(_) => y,
            Tree::Unary(f, a) => f.apply(eval(a, x, y)),
            Tree::Binary(f, a, b) => f.apply(eval(a, x, y), eval(b, x, y)),
        }
    }

    #[test]
    fn precedence_and_associativity_follow_the_usual_conventions() {
        let cases: [(&str, f64); 12] = [
            ("1 + 2 * 3", 7.0),
            ("(1 + 2) * 3", 9.0),
            ("-x^2", -4.0),
            ("2^3^2", 512.0),
            ("2**3", 8.0),
            ("x^-1", 0.5),
            ("8 / 2 / 2", 2.0),
            ("1 - 2 - 3", -4.0),
            ("k*x*y", 30.0),
            ("atan2(y, x)", 5f64.atan2(2.0)),
            ("max(x, y) - min(x, y)", 3.0),
            ("1.5e1 + .5 + 2E-1", 15.7),
        ];
        for (text, want) in cases {
            let got = eval(&parse(text, &Xy).unwrap(), 2.0, 5.0);
            assert!((got - want).abs() < 1e-12, "{text}: {got} vs {want}");
        }
    }

    #[test]
    fn errors_give_the_position_and_what_was_expected() {
        let cases = [
            ("x * cos(y", 10, "expected `,` or `)`, found the end"),
            ("x + * y", 5, "expected a number, a name or `(`, found `*`"),
            ("x y", 3, "expected an operator or the end, found `y`"),
            ("2 * z", 5, "unknown name `z` (expected one of: x, y, k)"),
            ("foo(x)", 1, "unknown function `foo`"),
            ("atan2(x)", 1, "`atan2` takes 2 arguments, got 1"),
            ("sin(x, y)", 1, "`sin` takes 1 argument, got 2"),
            ("(x + 1", 7, "expected `)`, found the end"),
            ("", 1, "expected a number, a name or `(`, found the end"),
        ];
        for (text, at, start) in cases {
            let e = parse(text, &Xy).unwrap_err();
            assert_eq!(e.at, at, "{text}: {e:?}");
            assert!(e.message.starts_with(start), "{text}: {e:?}");
        }
    }
}
