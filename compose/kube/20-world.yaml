---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "zswarm-kube100-world"
  labels:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/version": "0.1.0"
    "app.kubernetes.io/part-of": "zswarm"
    "app.kubernetes.io/managed-by": "zswarm-kube"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "world"
spec:
  ttlSecondsAfterFinished: 86400
  activeDeadlineSeconds: 4620
  backoffLimit: 2
  podFailurePolicy:
    rules:
      - action: "FailJob"
        onExitCodes:
          containerName: "world"
          operator: "In"
          values:
            - 2
            - 3
            - 5
      - action: "Ignore"
        onPodConditions:
          - type: "DisruptionTarget"
  template:
    metadata:
      labels:
        "app.kubernetes.io/name": "zswarm"
        "app.kubernetes.io/instance": "kube100"
        "app.kubernetes.io/version": "0.1.0"
        "app.kubernetes.io/part-of": "zswarm"
        "app.kubernetes.io/managed-by": "zswarm-kube"
        "zswarm/run": "kube100"
        "app.kubernetes.io/component": "world"
    spec:
      restartPolicy: "Never"
      serviceAccountName: "zswarm-kube100"
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: "RuntimeDefault"
      containers:
        - name: "world"
          image: "zswarm-world:latest"
          imagePullPolicy: "IfNotPresent"
          args:
            - "--scenario"
            - "/etc/zswarm/scenario.json"
            - "--out"
            - "/runs/kube100"
          env:
            - name: "ZSWARM_RUN"
              value: "kube100"
            - name: "ZSWARM_CONNECT"
              value: "tcp/zswarm-kube100-router:7447"
            - name: "ZSWARM_HEARTBEAT"
              value: "/tmp/zswarm.heartbeat"
          readinessProbe:
            exec:
              command:
                - "sh"
                - "-c"
                - "test \"$(( $(date +%s) - $(stat -c %Y /tmp/zswarm.heartbeat 2>/dev/null || echo 0) ))\" -lt 15"
            initialDelaySeconds: 10
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          livenessProbe:
            exec:
              command:
                - "sh"
                - "-c"
                - "test \"$(( $(date +%s) - $(stat -c %Y /tmp/zswarm.heartbeat 2>/dev/null || echo 0) ))\" -lt 15"
            initialDelaySeconds: 120
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          volumeMounts:
            - name: "scenario"
              mountPath: "/etc/zswarm"
              readOnly: true
            - name: "runs"
              mountPath: "/runs"
          resources:
            requests:
              cpu: "500m"
              memory: "512Mi"
            limits:
              memory: "1Gi"
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop:
                - "ALL"
            runAsNonRoot: true
            runAsUser: 10001
            runAsGroup: 10001
      volumes:
        - name: "scenario"
          configMap:
            name: "zswarm-kube100-scenario"
        - name: "runs"
          persistentVolumeClaim:
            claimName: "zswarm-kube100-runs"
