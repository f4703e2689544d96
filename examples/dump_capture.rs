fn main() {
    for a in std::env::args().skip(1) {
        match quadrig::io::read(&a) {
            Ok(c) => {
                let miss: f64 =
                    c.positions.missing_fraction().iter().sum::<f64>() / c.markers().max(1) as f64;
                println!(
                    "{a}: {} frames x {} markers @ {} {} first {} missing {:.3} events {}",
                    c.frames(),
                    c.markers(),
                    c.rate,
                    c.units.as_str(),
                    c.first_frame,
                    miss,
                    c.events.len()
                );
                println!("  labels {:?}", &c.labels[..c.labels.len().min(8)]);
                for w in &c.warnings {
                    println!("  warn: {w}");
                }
            }
            Err(e) => println!("ERR {e}"),
        }
    }
}
