//! Generic dynamics: Featherstone's algorithms run on the model description at run time.
