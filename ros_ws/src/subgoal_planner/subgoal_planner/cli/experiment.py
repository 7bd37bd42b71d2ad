def main(args=None) -> int:
    print("hello")
    return 0
