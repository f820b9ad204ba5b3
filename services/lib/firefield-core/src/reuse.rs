//! Vectors kept from one call to the next (`DbscanWorkspace`, `RegistrationWorkspace`,
//! `InsertWorkspace`, `SearchWorkspace`): a fresh multi-megabyte vector costs a page fault per
//! 4 KiB on first touch, about 2.8 µs each on the machine of docs/performance.md, while a kept
//! one stays mapped.

/// `buffer`'s allocation, emptied: reused, its pages stay mapped.
pub(crate) fn emptied<T>(buffer: &mut Vec<T>) -> Vec<T> {
    let mut v = std::mem::take(buffer);
    v.clear();
    v
}

/// `buffer`'s allocation holding `len` copies of `value`.
pub(crate) fn filled<T: Clone>(buffer: &mut Vec<T>, len: usize, value: T) -> Vec<T> {
    let mut v = emptied(buffer);
    v.resize(len, value);
    v
}

/// `buffer`'s allocation holding `len` values, for a vector whose every element is written
/// before it is read: what the last call left in it stays (fresh elements are `value`), so the
/// vector is not written twice.
pub(crate) fn sized<T: Clone>(buffer: &mut Vec<T>, len: usize, value: T) -> Vec<T> {
    let mut v = std::mem::take(buffer);
    v.truncate(len);
    v.resize(len, value);
    v
}
