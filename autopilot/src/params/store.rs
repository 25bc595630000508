//! Parameter values: typed, range-checked, looked up by name or index.

use super::registry::{ParamDef, ParamKind, params};

/// A parameter value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// 32-bit integer.
    Int32(i32),
    /// 32-bit float.
    Float(f32),
}

impl ParamValue {
    /// The value as f64.
    pub fn as_f64(self) -> f64 {
        match self {
            Self::Int32(v) => f64::from(v),
            Self::Float(v) => f64::from(v),
        }
    }

    /// The kind of this value.
    pub fn kind(self) -> ParamKind {
        match self {
            Self::Int32(_) => ParamKind::Int32,
            Self::Float(_) => ParamKind::Float,
        }
    }
}

/// Why a set was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamError {
    /// No parameter of that name or index.
    Unknown,
    /// The value's type does not match the parameter's (e.g. 1.5 for an integer).
    WrongType,
    /// Outside [min, max], or not finite.
    OutOfRange,
}

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Unknown => "unknown parameter",
            Self::WrongType => "wrong type",
            Self::OutOfRange => "out of range",
        })
    }
}

impl std::error::Error for ParamError {}

/// The live parameter values, one per [`params()`] entry.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamStore {
    values: Vec<ParamValue>,
}

impl Default for ParamStore {
    fn default() -> Self {
        Self::new()
    }
}

fn default_value(d: &ParamDef) -> ParamValue {
    match d.kind {
        ParamKind::Int32 => ParamValue::Int32(d.default as i32),
        ParamKind::Float => ParamValue::Float(d.default as f32),
    }
}

impl ParamStore {
    /// Every parameter at its default.
    pub fn new() -> Self {
        Self {
            values: params().iter().map(default_value).collect(),
        }
    }

    /// Number of parameters (PARAM_VALUE `param_count`).
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Always false (the table is not empty); for API symmetry with `len`.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Index of `name` (exact, case-sensitive as PX4).
    pub fn index_of(&self, name: &str) -> Option<usize> {
        params().iter().position(|d| d.name == name)
    }

    /// Definition at `index`.
    pub fn def(&self, index: usize) -> Option<&'static ParamDef> {
        params().get(index)
    }

    /// Value at `index`.
    pub fn value(&self, index: usize) -> Option<ParamValue> {
        self.values.get(index).copied()
    }

    /// Value of `name`.
    pub fn get(&self, name: &str) -> Option<ParamValue> {
        self.index_of(name).and_then(|i| self.value(i))
    }

    /// A FLOAT parameter by name (`None` if unknown or an integer parameter).
    pub fn get_f32(&self, name: &str) -> Option<f32> {
        match self.get(name)? {
            ParamValue::Float(v) => Some(v),
            ParamValue::Int32(_) => None,
        }
    }

    /// An INT32 parameter by name (`None` if unknown or a float parameter).
    pub fn get_i32(&self, name: &str) -> Option<i32> {
        match self.get(name)? {
            ParamValue::Int32(v) => Some(v),
            ParamValue::Float(_) => None,
        }
    }

    /// A FLOAT parameter as f64, or `fallback` (for building configs).
    pub fn f64_or(&self, name: &str, fallback: f64) -> f64 {
        self.get_f32(name).map_or(fallback, f64::from)
    }

    /// Check `value` against the definition at `index` without applying it.
    pub fn validate(&self, index: usize, value: ParamValue) -> Result<(), ParamError> {
        let d = self.def(index).ok_or(ParamError::Unknown)?;
        if value.kind() != d.kind {
            return Err(ParamError::WrongType);
        }
        let v = value.as_f64();
        // f32 rounding of the limits (e.g. HOME_LAT = 90) must not refuse the limits themselves.
        let tol = match d.kind {
            ParamKind::Float => 1e-6 * d.max.abs().max(d.min.abs()).max(1.0),
            ParamKind::Int32 => 0.0,
        };
        if !v.is_finite() || v < d.min - tol || v > d.max + tol {
            return Err(ParamError::OutOfRange);
        }
        Ok(())
    }

    /// Set the parameter at `index`; returns the previous value. Refusals leave it unchanged.
    pub fn set_index(&mut self, index: usize, value: ParamValue) -> Result<ParamValue, ParamError> {
        self.validate(index, value)?;
        let slot = self.values.get_mut(index).ok_or(ParamError::Unknown)?;
        Ok(std::mem::replace(slot, value))
    }

    /// Set by name.
    pub fn set(&mut self, name: &str, value: ParamValue) -> Result<ParamValue, ParamError> {
        let i = self.index_of(name).ok_or(ParamError::Unknown)?;
        self.set_index(i, value)
    }

    /// Is the parameter at `index` at its default?
    pub fn is_default(&self, index: usize) -> bool {
        match (self.def(index), self.value(index)) {
            (Some(d), Some(v)) => default_value(d) == v,
            _ => true,
        }
    }

    /// (definition, value) pairs in wire order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static ParamDef, ParamValue)> + '_ {
        params().iter().zip(self.values.iter().copied())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn typed_accessors_and_validation() {
        let mut s = ParamStore::new();
        assert_eq!(s.get_f32("COM_OF_LOSS_T"), Some(1.0));
        assert_eq!(s.get_f32("MIS_TAKEOFF_ALT"), Some(2.5));
        assert_eq!(s.get_i32("MAV_SYS_ID"), Some(1));
        assert_eq!(s.get_i32("COM_OF_LOSS_T"), None);
        assert_eq!(
            s.set("COM_OF_LOSS_T", ParamValue::Float(2.0)),
            Ok(ParamValue::Float(1.0))
        );
        assert_eq!(
            s.set("COM_OF_LOSS_T", ParamValue::Float(61.0)),
            Err(ParamError::OutOfRange)
        );
        assert_eq!(
            s.set("COM_OF_LOSS_T", ParamValue::Float(f32::NAN)),
            Err(ParamError::OutOfRange)
        );
        assert_eq!(
            s.set("COM_OF_LOSS_T", ParamValue::Int32(2)),
            Err(ParamError::WrongType)
        );
        assert_eq!(
            s.set("NOPE", ParamValue::Int32(2)),
            Err(ParamError::Unknown)
        );
        assert_eq!(s.get_f32("COM_OF_LOSS_T"), Some(2.0));
        let i = s.index_of("COM_OF_LOSS_T").unwrap();
        assert!(!s.is_default(i));
        assert_eq!(
            s.set("HOME_LAT", ParamValue::Float(90.0)),
            Ok(ParamValue::Float(28.0653))
        );
    }
}
