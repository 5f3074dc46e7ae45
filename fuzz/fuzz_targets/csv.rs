//! CSV bytes through the shared CSV layer and its typed accessors.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(csv) = trial::csv_input::CsvFile::parse(std::path::Path::new("fuzz.csv"), data) {
        for row in &csv.rows {
            for col in 0..row.fields.len().min(csv.headers.len()) {
                let _ = csv.f64_at(row, col);
                let _ = csv.positive_at(row, col);
            }
        }
    }
});
