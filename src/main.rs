fn main() {
    std::process::exit(propel::cli::main());
}
