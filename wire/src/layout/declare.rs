//! The `sample!` form: one declaration per sample gives the struct and its
//! layout table.
//!
//! A declarative macro and not a derive: a derive would need a proc-macro
//! crate (syn, quote: minutes of every fresh build, and a crate that every
//! client links through `wire`), while all it has to do is to repeat each
//! field once into the struct and once into a constant table.
//!
//! ```ignore
//! sample! {
//!     /// What the sample is.
//!     #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
//!     #[type_name("pliant/Example/v1")]
//!     pub struct Example {
//!         /// Counter, 1 for the first sample.
//!         pub seq: u64,
//!         /// CLOCK_MONOTONIC when published, ns.
//!         #[unit = "ns"]
//!         pub stamp_ns: u64,
//!     }
//! }
//! ```
//!
//! The struct gets `#[repr(C)]`, the derives and the type name given; the
//! [`Sample`](super::Sample) implementation holds its table. `#[unit =
//! "…"]` is the field's SI unit (none: the field is no quantity); it is
//! only read by the macro, so it follows the doc comment and stands right
//! before the field.

/// Declares a wire sample struct and its [`Sample`](crate::layout::Sample)
/// table (see the module docs for the form).
macro_rules! sample {
    (
        $(#[doc = $doc:literal])*
        #[derive($($derive:ident),* $(,)?)]
        #[type_name($type_name:literal)]
        pub struct $name:ident {
            $(
                $(#[doc = $fdoc:literal])*
                $(#[unit = $unit:literal])?
                pub $field:ident : $ty:ty
            ),* $(,)?
        }
    ) => {
        $(#[doc = $doc])*
        #[derive($($derive),*)]
        #[repr(C)]
        #[type_name($type_name)]
        pub struct $name {
            $(
                $(#[doc = $fdoc])*
                pub $field: $ty,
            )*
        }

        impl $crate::layout::Sample for $name {
            const LAYOUT: &'static $crate::layout::TypeLayout = &$crate::layout::TypeLayout {
                rust_name: stringify!($name),
                type_name: $type_name,
                size: size_of::<$name>(),
                align: align_of::<$name>(),
                doc: concat!($($doc, "\n"),*),
                fields: &[$(
                    $crate::layout::FieldLayout {
                        name: stringify!($field),
                        offset: core::mem::offset_of!($name, $field),
                        size: size_of::<$ty>(),
                        scalar: <$ty as $crate::layout::FieldType>::SCALAR,
                        array_len: <$ty as $crate::layout::FieldType>::ARRAY_LEN,
                        unit: concat!("" $(, $unit)?),
                        doc: concat!($($fdoc, "\n"),*),
                    },
                )*],
            };
        }

        const _: () = $crate::layout::check_declared(
            <$name as $crate::layout::Sample>::LAYOUT,
        );

        // SAFETY: every field's type is a `FieldType` (the table above names
        // each through that trait, so any other type fails to build), and
        // `check_declared` just proved that the fields tile the struct.
        unsafe impl $crate::layout::Plain for $name {}
    };
}
pub(crate) use sample;
