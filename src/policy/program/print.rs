pub mod print {}
