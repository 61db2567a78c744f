//! The Real inputs and outputs a model keeps side by side in arrays ([`Model::inputs`], [`Model::outputs`]): the
//! table's rows that read and write those arrays, and where those rows are, which the instance's hot set and get
//! calls index directly instead of going through the table.

use super::model::Model;
use super::variables::{Causality, Kept, Variable};

impl<M: Model> Variable<M> {
    /// A Real input that the model keeps at index `I` of its array of inputs ([`Model::inputs`]), starting at
    /// `start`: its accessors read and write that element, so that the hot `fmi2SetReal` may write there directly
    /// and still do what the table says. The rows of a model's inputs follow one another in the order of `I`
    /// ([`kept_rows`] checks).
    pub const fn input<const I: usize>(name: &'static str, description: &'static str, start: f64) -> Self {
        let mut row =
            Self::real(name, description, Causality::Input, input_value::<M, I>).start_real(start, set_input::<M, I>);
        row.kept_in = Some((Kept::Inputs, I));
        row
    }

    /// A Real output that the model keeps at index `I` of its array of outputs ([`Model::outputs`]), read from
    /// there, as [`Variable::input`] is for inputs.
    pub const fn output<const I: usize>(name: &'static str, description: &'static str) -> Self {
        let mut row = Self::real(name, description, Causality::Output, output_value::<M, I>);
        row.kept_in = Some((Kept::Outputs, I));
        row
    }
}

fn input_value<M: Model, const I: usize>(model: &M) -> f64 {
    model.inputs()[I]
}

fn set_input<M: Model, const I: usize>(model: &mut M, value: f64) {
    model.inputs_mut()[I] = value;
}

fn output_value<M: Model, const I: usize>(model: &M) -> f64 {
    model.outputs()[I]
}

/// Where the rows of the variables `M` keeps in the array `kept` are: (value reference of the first, how many),
/// so that variable `vr` is at index `vr - first` of the array. (0, 0) for a model without such variables. The
/// build fails if the rows do not follow one another in the order of their indices, or are more than 64 (the
/// hot calls' masks have 64 bits).
pub const fn kept_rows<M: Model>(kept: Kept) -> (u32, u32) {
    let table = M::VARIABLES;
    let (mut first, mut count, mut vr) = (0, 0, 0);
    while vr < table.len() {
        if let Some((array, index)) = table[vr].kept_in {
            if array as u8 == kept as u8 {
                if count == 0 {
                    first = vr;
                }
                assert!(index == count && vr == first + count, "the rows of an array do not follow one another in order");
                count += 1;
            }
        }
        vr += 1;
    }
    assert!(count <= 64, "more than 64 variables in one array: the per-state masks have 64 bits");
    (first as u32, count as u32)
}

