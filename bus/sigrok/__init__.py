"""The bus's sigrok protocol decoder (`mrowa/`, installed by `mrowa trace install`)."""
